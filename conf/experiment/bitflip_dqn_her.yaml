# @package _global_
# DQN + HER on bit flipping (env=bitflip, 15 bits as in the HER paper's and SB3's tests): HER future with 4 goals,
# gamma 0.95, [64, 64] ReLU Q-network; the goal (all ones) is almost never met at random, HER learns it anyway.
defaults:
  - override /env: bitflip
  - override /algo: dqn
env:
  bits: 15
  num_envs: 1
algo:
  her: true
  her_k: 4
  her_strategy: future
  lr: 1e-3
  gamma: 0.95
  batch_size: 256
  buffer_size: 100000
  learning_starts: 500
  steps_per_batch: 1
  updates_per_batch: 1
  eps_frames: 2000
  target_update_interval: 250
network:
  hidden: [64, 64]
  activation: relu
eval:
  episodes: 10
train:
  frames: 20000
