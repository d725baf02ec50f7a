# @package _global_
# Ours against thesis Table 6's DQL on Catch (thesis: 27 after 76k steps, 7475.5 s).
# Measured here (2-core CPU, torch single-threaded, one job at a time), seed 0: the same learner with
# 16 envs (4 steps each per batch) and eps_end 0.01 ran ~1400 frames/s and plateaued at windows of
# 24.6-25.7 from 130 s to 240 s (a few misses per window among 16 streams); hence 4 envs and almost
# no exploration noise at the end. The 3-seed result is in README.md (scripts/bench_thesis.py --table 6
# --tuned --algos dqn --seeds 3 --seconds 600 --stop-at-max): 3/3 at lr 2.5e-4, 2/3 at 5e-4.
defaults:
  - override /env: catch
  - override /algo: dqn
  - override /network: cnn
env:
  # 4 envs: a window reaches 27 only when every stream catches all of its 27 balls in it
  # (docs/metrics.md); learning costs the same per frame whatever the number of envs
  num_envs: 4
  frame_stack: 1                     # one frame shows Catch's whole state (straight, constant-speed balls)
algo:
  lr: 2.5e-4                         # Nature DQN's; at 5e-4 seed 2 plateaued at 23-26 per window
  gamma: 0.99
  steps_per_batch: 16                # 64 frames per learning phase ...
  updates_per_batch: 2               # ... 2 updates of 128: 4 replayed samples per frame
  batch_size: 128
  buffer_size: 50000                 # ~0.65 GB of uint8 80x80 frames (observation and next)
  learning_starts: 2000
  target_network: true               # the standard stabiliser the thesis left out
  double_dqn: true
  target_update_interval: 250        # gradient steps (8k frames) between hard target updates
  exploration: egreedy
  eps_end: 0.002                     # the training windows count exploratory actions too
  eps_frames: 20000
  loss_function: smooth_l1           # Huber, as Nature DQN
network:
  # Mnih et al. (2013)'s two convs on frames average-pooled to 40x40, then 256 units (see the PPO preset)
  encoder: nips
  downsample: 2
  hidden: [256]
  activation: relu
train:
  seconds: 9000                      # Table 6 budget (4.3)
  frames: 1000000000                 # never binds
