# @package _global_
# Ours against thesis Table 6's REINFORCE + LSTM on Catch. UNTUNED (9000 s budget): as
# thesis_catch_reinforce_tuned, with one 128-unit LSTM layer instead of frame stacking.
defaults:
  - override /env: catch
  - override /algo: reinforce
  - override /network: lstm
env:
  num_envs: 16
  frame_stack: 1                     # the LSTM carries the history
algo:
  lr: 2.5e-4
  baseline: true
  normalize_advantage: true
  steps_per_batch: 64
network:
  hidden_size: 128
  num_layers: 1                      # one layer: half the recurrent cost of the thesis's two
  hidden: []
  activation: relu
train:
  seconds: 9000                      # Table 6 budget (4.3)
  frames: 1000000000                 # never binds
