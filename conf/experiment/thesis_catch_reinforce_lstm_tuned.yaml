# @package _global_
# Ours against thesis Table 6's REINFORCE + LSTM on Catch (thesis: 27 after 374k steps, 1906.4 s).
# thesis_catch_reinforce_tuned (return_horizon 150, gamma 0.97, the cheap CNN on one frame) with
# one 128-unit LSTM layer after the CNN, and the baseline as a head on the policy's CNN and LSTM
# (algo.shared_network: one network to run and train, not two). Each update runs the network over
# the span of steps it learns, from the recurrent states the collector stored, one step per chunk
# (algo.bptt_steps=1: the state carries the history forward, the gradient stops at it).
# Tried on seed 0 (381 s each, a fifth of the thesis's time; README.md): 16-step chunks stayed at
# random level for 400k frames; 4-step chunks reached 18.0 in 300 s; 1-step chunks with a separate
# baseline 22.1, shared 26.75, shared with 16-step batches 26.25, with lr 3.5e-4 25.6 (plateaus of
# ~25: a window of 27 needs every stream to catch all its balls, and 8 streams rarely all do).
# 4 envs x 32 steps at lr 3.5e-4: seed 0 at 27 in 322.1 s; the 3-seed bench: 1/3 at entropy_coeff
# 0.01 (305.3 s; seeds 1 / 2 best 25.5 / 26.5, seed 2's policy turned deterministic at 150 s and
# stayed at random level for 2 minutes), 1/3 at 0.02 (these values: seed 2 at 263.2 s, seeds 0 / 1
# best 26.8 / 26.5, no collapse; the policy's entropy stayed near 0.7). Hence the late anneal below:
# 0.02 while the policy learns to catch, then down to 0.005 over 200k frames, a sharper policy for
# the last windows: 3/3 (334.1 / 322.5 / 274.0 s). Annealed from 250k frames: 2/3 (seed 0 at 430.4
# s); from the start (to 0 over 400k frames): seed 0 collapsed at a weight of 0.009 (entropy 0.22,
# windows ~10 from 160 s on).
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
  entropy_anneal_start: 200000       # frames (~160 s): most seeds catch ~20 of 27 balls by then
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
