# @package _global_
# Ours against thesis Table 6's REINFORCE on Catch (thesis: 27 after 530k steps, 1971.5 s).
# Catch episodes last until the score reaches +-25 (~1500 steps): waiting for each to end gave
# about one gradient step per 1500 frames and no progress in 275 s. With return_horizon a step is
# learned once 150 of its successors are known (0.97^150 < 1%), so every 128-frame batch is one
# update; gamma 0.97 keeps the return about the next ball or two, not the many after it (less
# variance; the action only moves the bar for the current ball). lr 1e-3 collapsed the policy to a
# deterministic one within 80k frames (gradient norm 1e-5). Seed 0 (200 s, while another
# benchmark shared the 2 cores): a 21 window at 102 s; 3 seeds in README.md.
defaults:
  - override /env: catch
  - override /algo: reinforce
  - override /network: cnn
env:
  num_envs: 8
  frame_stack: 1                     # one frame shows the whole state (see thesis_catch_ppo_tuned)
algo:
  lr: 2.5e-4
  gamma: 0.97
  return_horizon: 150
  entropy_coeff: 0.01               # seed 2 collapsed to a deterministic policy without it (7.8 at 67 s, then nothing)
  baseline: true                     # learned V(s): same expected gradient, lower variance (Williams 1992)
  normalize_advantage: true
  steps_per_batch: 16                # 128 frames per update
network:
  encoder: nips                      # the cheap CNN of thesis_catch_ppo_tuned
  downsample: 2
  hidden: [256]
  activation: relu
train:
  seconds: 9000                      # Table 6 budget (4.3)
  frames: 1000000000                 # never binds
