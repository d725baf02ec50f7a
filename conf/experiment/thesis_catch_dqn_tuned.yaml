# @package _global_
# Ours against thesis Table 6's DQL on Catch. UNTUNED: a 9000 s budget cannot be tuned here; these
# are Nature-DQN-style choices (Mnih et al., 2015) scaled to this short-horizon task.
defaults:
  - override /env: catch
  - override /algo: dqn
  - override /network: cnn
env:
  num_envs: 16                       # batched native envs: collection costs ~nothing next to the CNN updates
  frame_stack: 3
algo:
  lr: 2.5e-4                         # Nature DQN's order of magnitude for Adam on pixels
  steps_per_batch: 4                 # 64 frames per learning phase ...
  updates_per_batch: 4               # ... 4 updates of 64: 4 replayed samples per frame (Nature: 8)
  batch_size: 64
  buffer_size: 50000                 # ~2 GB of uint8 frames; Catch forgets nothing it needs in 50k frames
  learning_starts: 2000
  target_network: true               # the standard stabiliser the thesis left out
  double_dqn: true
  target_update_interval: 500        # gradient steps (32k frames) between hard target updates
  exploration: egreedy
  eps_end: 0.02
  eps_frames: 40000
  loss_function: smooth_l1           # Huber, as Nature DQN
network:
  hidden: [512]                      # the full Nature head
  activation: relu
train:
  seconds: 9000                      # Table 6 budget (4.3)
  frames: 1000000000                 # never binds
