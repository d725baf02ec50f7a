# @package _global_
# SAC tuned on Pendulum-v1 (tests/test_algos_offpolicy.py): ReLU [128, 128] networks, 32 updates
# of 128 transitions per 64 frames (4 envs x 16 steps), tau 0.005, alpha learned (target entropy -1;
# results: docs/tuning.md).
defaults:
  - override /env: pendulum
  - override /algo: sac
  - override /network: mlp
env:
  num_envs: 4
algo:
  lr: 1e-3
  critic_lr: 2e-3
  steps_per_batch: 16
  updates_per_batch: 32
  batch_size: 128
  tau: 0.005
  learning_starts: 1000
network:
  hidden: [128, 128]
  activation: relu
metrics:
  target_return: -300
