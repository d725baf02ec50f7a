# @package _global_
# TD3 tuned on Pendulum-v1 (tests/test_algos_offpolicy.py): ReLU [128, 128] networks, 32 updates
# of 128 transitions per 64 frames (4 envs x 16 steps), actor and targets every 2nd update; the
# paper's noises scaled to the [-2, 2] torque (smoothing 0.2 and clip 0.5 of max_action; results: docs/tuning.md).
defaults:
  - override /env: pendulum
  - override /algo: td3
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
  exploration_noise: 0.4
  policy_noise: 0.4
  noise_clip: 1.0
network:
  hidden: [128, 128]
  activation: relu
metrics:
  target_return: -300
