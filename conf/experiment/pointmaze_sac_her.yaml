# @package _global_
# SAC + HER on gymnasium-robotics' PointMaze_UMaze-v3 (sparse reward): RL Zoo has no maze entry, so RL Zoo's
# FetchReach SAC + HER values (hyperparams/sac.yml): HER future with 4 goals, Adam 1e-3, batch 256, gamma 0.95,
# one gradient step per env step after 1000 random frames, [256, 256] ReLU networks, a 1M buffer.
defaults:
  - override /env: robotics
  - override /algo: sac
env:
  name: pointmaze
  id: PointMaze_UMaze-v3
  num_envs: 1
algo:
  her: true
  her_k: 4
  her_strategy: future
  lr: 1e-3
  critic_lr: 1e-3
  alpha_lr: 1e-3
  gamma: 0.95
  batch_size: 256
  buffer_size: 1000000
  learning_starts: 1000
  steps_per_batch: 1
  updates_per_batch: 1
  tau: 0.005
network:
  hidden: [256, 256]
  activation: relu
eval:
  episodes: 10
train:
  frames: 100000
