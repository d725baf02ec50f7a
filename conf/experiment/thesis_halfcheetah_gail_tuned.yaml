# @package _global_
# Ours against thesis Table 10's GAIL on HalfCheetah-v5: 16 envs, the [256, 256] ReLU MLP of the SAC expert,
# a longer BC warm start (30 epochs over the dataset, lr 1e-3, gradients clipped at 10 rather than PPO's 0.5) and
# a very small PPO learning rate (1e-5) so PPO keeps the warm start (docs/tuning.md). Pass algo.dataset=PATH.
defaults:
  - override /env: halfcheetah
  - override /algo: gail
  - override /network: mlp
env:
  num_envs: 16
algo:
  lr: 1.0e-5
  bc_epochs: 30
  max_grad_norm: 10.0
network:
  hidden: [256, 256]
  activation: relu
train:
  seconds: 13000                     # Table 10 budget (4.5)
  frames: 1000000000                 # never binds
