# @package _global_
# Ours against thesis Table 11's DQL on the driving task: the Nature-DQN-style choices of
# thesis_catch_dqn_tuned, the env's 8 batched envs, the cheap CNN of the Catch presets (results: docs/tuning.md).
defaults:
  - override /env: driving
  - override /algo: dqn
  - override /network: cnn
env:
  num_envs: 8
  frame_stack: 3
algo:
  lr: 2.5e-4
  steps_per_batch: 8                 # 64 frames per learning phase ...
  updates_per_batch: 4               # ... 4 updates of 64
  batch_size: 64
  buffer_size: 50000                 # ~2 GB of uint8 frames
  learning_starts: 2000
  target_network: true
  double_dqn: true
  target_update_interval: 500
  exploration: egreedy
  eps_end: 0.02
  eps_frames: 30000                  # ~100+ episodes of at most 300 steps
  loss_function: smooth_l1
network:
  # Mnih et al. (2013)'s two convs on frames average-pooled to 42x42 (as thesis_catch_ppo_tuned)
  encoder: nips
  downsample: 2
  hidden: [256]
  activation: relu
train:
  seconds: 2300                      # Table 11 budget (4.6)
  frames: 1000000000                 # never binds
