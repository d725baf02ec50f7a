# @package _global_
# Ours against thesis Table 6's PPO on Catch (thesis: 27 after 470k steps, 2812.3 s): 8 envs, one frame,
# Mnih et al. (2013)'s small CNN on pooled frames, no entropy bonus (tuning history: docs/tuning.md).
defaults:
  - override /env: catch
  - override /algo: ppo
  - override /network: cnn
env:
  # 8 envs: a window reaches 27 only when every stream catches all of its 27 balls in it
  # (docs/metrics.md), 216 catches in a row here; more envs add throughput but make that rarer
  num_envs: 8
  # one frame: Catch's balls move in a straight line at constant speed, so one frame shows the whole
  # state (the thesis stacked 3); a third of the first conv's cost
  frame_stack: 1
algo:
  lr: 5.0e-4
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.2
  steps_per_batch: 128               # 1024 frames per batch
  epochs: 4
  minibatches: 4                     # 256 frames per gradient step
  entropy_coeff: 0.0                 # the training windows count sampled actions: no bonus that keeps them random
network:
  # Mnih et al. (2013)'s two convs (16x8x8/4, 32x4x4/2) on frames average-pooled to 40x40 (the 4x4 ball
  # stays a 2x2 blob), then 256 units: a small fraction of the Nature CNN's training cost per frame on 80x80
  encoder: nips
  downsample: 2
  hidden: [256]
  activation: relu
train:
  seconds: 9000                      # Table 6 budget (4.3)
  frames: 1000000000                 # never binds
