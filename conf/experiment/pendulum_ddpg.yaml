# @package _global_
# DDPG tuned on Pendulum-v1 (tests/test_algos_offpolicy.py): ReLU [128, 128] actor and critic (the action
# joins the critic's second layer), 32 updates of 128 transitions per 64 frames (4 envs x 16 steps), tau 0.005,
# a light critic L2, OU noise of stationary std ~1 on the [-2, 2] torque (results: docs/tuning.md).
defaults:
  - override /env: pendulum
  - override /algo: ddpg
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
  critic_weight_decay: 1e-4
  learning_starts: 1000
  ou_sigma: 0.5
network:
  hidden: [128, 128]
  activation: relu
metrics:
  target_return: -300
