# @package _global_
# Ours against thesis Table 6's DQL on Catch (thesis: 27 after 76k steps, 7475.5 s): Nature DQN's
# stabilisers (target network, double DQN, Huber loss) on 4 envs with almost no exploration noise at the
# end, and the cheap CNN of the PPO preset (tuning history: docs/tuning.md).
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
  lr: 2.5e-4                         # Nature DQN's (twice that plateaued below the thesis's max)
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
