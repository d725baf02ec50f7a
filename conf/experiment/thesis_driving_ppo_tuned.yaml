# @package _global_
# Ours against thesis Table 11's PPO on the driving task. UNTUNED (2300 s budget): Schulman et al.
# (2017)'s Atari values, with the env's 8 batched envs.
defaults:
  - override /env: driving
  - override /algo: ppo
  - override /network: cnn
env:
  num_envs: 8
  frame_stack: 3
algo:
  lr: 2.5e-4
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.1
  steps_per_batch: 128               # 1024 frames per batch
  epochs: 4
  minibatches: 4
  entropy_coeff: 0.01
network:
  hidden: [512]
  activation: relu
train:
  seconds: 2300                      # Table 11 budget (4.6)
  frames: 1000000000                 # never binds
