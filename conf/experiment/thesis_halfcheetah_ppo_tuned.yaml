# @package _global_
# Ours against thesis Table 10's PPO on HalfCheetah: Schulman et al. (2017)'s MuJoCo values (their Table 3:
# lr 3e-4, 10 epochs, gamma 0.99, lambda 0.95, clip 0.2, 2 x 64 tanh; no observation normalisation, not built
# here) with 16 envs x 128 steps and minibatches of 512 rather than 64 (tuning history: docs/tuning.md).
defaults:
  - override /env: halfcheetah
  - override /algo: ppo
  - override /network: mlp
env:
  num_envs: 16
algo:
  lr: 3.0e-4
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.2
  steps_per_batch: 128               # 16 x 128 = 2048 frames per batch
  epochs: 10
  minibatches: 4                     # 512 frames each: 40 gradient steps per 2048 frames instead of 320
network:
  hidden: [64, 64]
  activation: tanh
train:
  seconds: 13000                     # Table 10 budget (4.5)
  frames: 1000000000                 # never binds
