# @package _global_
# Ours against thesis Table 6's REINFORCE + LSTM on Catch (thesis: 27 after 374k steps, 1906.4 s):
# thesis_catch_reinforce_tuned with one 128-unit LSTM layer after the CNN, the baseline as a head on the
# policy's CNN and LSTM, one-step BPTT chunks and a late entropy anneal (tuning history: docs/tuning.md).
defaults:
  - override /env: catch
  - override /algo: reinforce
  - override /network: lstm
env:
  num_envs: 4                        # 4 streams per window (as thesis_catch_dqn_tuned): 8 rarely all catch every ball
  frame_stack: 1
algo:
  lr: 3.5e-4
  gamma: 0.97
  return_horizon: 150
  baseline: true
  normalize_advantage: true
  steps_per_batch: 32                # 128 frames per update
  entropy_coeff: 0.02
  entropy_anneal_start: 200000       # frames: by then most seeds catch most of the balls
  entropy_anneal_frames: 200000
  entropy_coeff_final: 0.005
  bptt_steps: 1
  shared_network: true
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
