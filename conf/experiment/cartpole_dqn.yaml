# @package _global_
# DQN tuned on CartPole-v1 (tests/test_learning.py, scripts/bench_peers.py): a ReLU [128, 128]
# Q-network, 16 updates of 256 transitions per 128 frames, hard target update every 6 updates.
defaults:
  - override /env: cartpole
  - override /algo: dqn
  - override /network: mlp
env:
  num_envs: 8
algo:
  lr: 2.3e-3
  steps_per_batch: 16
  updates_per_batch: 16
  batch_size: 256
  target_update_interval: 6
  eps_frames: 8000
  eps_end: 0.04
network:
  hidden: [128, 128]
  activation: relu
metrics:
  target_return: 475
