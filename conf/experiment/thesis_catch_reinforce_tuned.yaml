# @package _global_
# Ours against thesis Table 6's REINFORCE on Catch. UNTUNED (9000 s budget): a learned baseline,
# 16 envs, a larger step size than the thesis's 1e-4.
defaults:
  - override /env: catch
  - override /algo: reinforce
  - override /network: cnn
env:
  num_envs: 16                       # more finished episodes per update: lower-variance gradients
  frame_stack: 3
algo:
  lr: 2.5e-4
  baseline: true                     # learned V(s): same expected gradient, lower variance (Williams 1992)
  normalize_advantage: true
  steps_per_batch: 64
network:
  hidden: [512]
  activation: relu
train:
  seconds: 9000                      # Table 6 budget (4.3)
  frames: 1000000000                 # never binds
