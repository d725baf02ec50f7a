# @package _global_
# Ours against thesis Table 10's PPO on HalfCheetah. UNTUNED (13000 s budget): Schulman et al.
# (2017)'s MuJoCo values (their Table 3: horizon 2048, lr 3e-4, 10 epochs, minibatch 64, gamma
# 0.99, lambda 0.95, clip 0.2, 2 x 64 tanh), 2048 frames per batch from 8 envs. Without their
# observation normalisation (not built here).
defaults:
  - override /env: halfcheetah
  - override /algo: ppo
  - override /network: mlp
env:
  num_envs: 8
algo:
  lr: 3.0e-4
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.2
  steps_per_batch: 256               # 8 x 256 = 2048 frames per batch
  epochs: 10
  minibatches: 32                    # 64 frames each
network:
  hidden: [64, 64]
  activation: tanh
train:
  seconds: 13000                     # Table 10 budget (4.5)
  frames: 1000000000                 # never binds
