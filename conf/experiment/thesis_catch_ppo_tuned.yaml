# @package _global_
# Ours against thesis Table 6's PPO on Catch. UNTUNED (9000 s budget): Schulman et al. (2017)'s
# Atari values (their Table 5), with 16 batched envs.
defaults:
  - override /env: catch
  - override /algo: ppo
  - override /network: cnn
env:
  num_envs: 16
  frame_stack: 3
algo:
  lr: 2.5e-4                         # Atari PPO
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.1
  steps_per_batch: 128               # horizon 128: 2048 frames per batch
  epochs: 4
  minibatches: 4
  entropy_coeff: 0.01
network:
  hidden: [512]
  activation: relu
train:
  seconds: 9000                      # Table 6 budget (4.3)
  frames: 1000000000                 # never binds
