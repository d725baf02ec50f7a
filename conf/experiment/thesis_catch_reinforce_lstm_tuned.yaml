# @package _global_
# Ours against thesis Table 6's REINFORCE + LSTM on Catch (thesis: 27 after 374k steps, 1906.4 s).
# thesis_catch_reinforce_tuned (return_horizon 150, gamma 0.97, the cheap CNN on one frame) with
# one 128-unit LSTM layer after the CNN instead of the 256-unit layer: the LSTM carries the history.
# Each update runs the CNN and LSTM over the span of steps it learns, from the recurrent states the
# collector stored, cut into 16-step chunks for backpropagation (algo.bptt_steps): on CartPole at lr
# 1e-3, whole spans reached returns of 80 and then diverged (gradient norm 130), 16-step chunks 500
# within 82k frames (one seed each). NOT YET TUNED for Catch: seed 0 (these values) was still at
# random level (-9 to -16 per window) after 400k frames / 275 s, where the CNN preset is at ~24.
defaults:
  - override /env: catch
  - override /algo: reinforce
  - override /network: lstm
env:
  num_envs: 8
  frame_stack: 1
algo:
  lr: 2.5e-4
  gamma: 0.97
  return_horizon: 150
  baseline: true
  normalize_advantage: true
  steps_per_batch: 32                # 256 frames per update
  entropy_coeff: 0.01
  bptt_steps: 16
network:
  encoder: nips
  downsample: 2
  hidden_size: 128
  num_layers: 1                      # one layer: half the recurrent cost of the thesis's two
  hidden: []
  activation: relu
train:
  seconds: 9000                      # Table 6 budget (4.3)
  frames: 1000000000                 # never binds
