# @package _global_
# Ours against thesis Table 8's PPO on BallBalance. UNTUNED (1000 s budget): close to Unity
# ML-Agents' own 3DBall PPO settings (2 x 128 units, lr 3e-4, gamma 0.99, lambda 0.95-0.99,
# few epochs), with 16 batched envs.
defaults:
  - override /env: ballbalance
  - override /algo: ppo
  - override /network: mlp
env:
  num_envs: 16
algo:
  lr: 3.0e-4
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.2
  steps_per_batch: 64                # 1024 frames per batch, the thesis's batch size
  epochs: 4
  minibatches: 4
network:
  hidden: [128, 128]
  activation: tanh
train:
  seconds: 1000                      # Table 8 budget (4.4)
  frames: 1000000000                 # never binds
