# @package _global_
# Ours against thesis Table 11's PPO on the driving task: Schulman et al. (2017)'s Atari values
# with twice their step size, the env's 8 batched envs, the cheap CNN of the Catch presets, one
# trunk shared by actor and critic (algo.shared_network; tuning history: docs/tuning.md).
defaults:
  - override /env: driving
  - override /algo: ppo
  - override /network: cnn
env:
  num_envs: 8
  frame_stack: 3
algo:
  lr: 5.0e-4
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.1
  steps_per_batch: 128               # 1024 frames per batch
  epochs: 4
  minibatches: 4
  entropy_coeff: 0.01
  shared_network: true               # one trunk for actor and critic (as Schulman et al. on Atari)
network:
  # Mnih et al. (2013)'s two convs on frames average-pooled to 42x42 (as thesis_catch_ppo_tuned)
  encoder: nips
  downsample: 2
  hidden: [512]
  activation: relu
train:
  seconds: 2300                      # Table 11 budget (4.6)
  frames: 1000000000                 # never binds
