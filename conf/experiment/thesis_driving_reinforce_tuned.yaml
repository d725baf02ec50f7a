# @package _global_
# Ours against thesis Table 11's REINFORCE on the driving task. UNTUNED (2300 s budget): a learned
# baseline, 8 batched envs, a larger step size than the thesis's 5e-5.
defaults:
  - override /env: driving
  - override /algo: reinforce
  - override /network: cnn
env:
  num_envs: 8
  frame_stack: 3
algo:
  lr: 2.5e-4
  baseline: true
  normalize_advantage: true
  steps_per_batch: 64
network:
  # Mnih et al. (2013)'s two convs on frames average-pooled to 42x42 (as thesis_catch_ppo_tuned)
  encoder: nips
  downsample: 2
  hidden: [256]
  activation: relu
train:
  seconds: 2300                      # Table 11 budget (4.6)
  frames: 1000000000                 # never binds
