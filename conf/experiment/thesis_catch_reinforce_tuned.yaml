# @package _global_
# Ours against thesis Table 6's REINFORCE on Catch (thesis: 27 after 530k steps, 1971.5 s): returns
# cut at a 150-step horizon so that every 128-frame batch is an update, gamma 0.97, an entropy bonus
# and the cheap CNN of thesis_catch_ppo_tuned on one frame (tuning history: docs/tuning.md).
defaults:
  - override /env: catch
  - override /algo: reinforce
  - override /network: cnn
env:
  num_envs: 8
  frame_stack: 1                     # one frame shows the whole state (see thesis_catch_ppo_tuned)
algo:
  lr: 2.5e-4
  gamma: 0.97                        # the return is about the next ball or two: the action only moves the bar for the current one
  return_horizon: 150                # a step is learned once 150 successors are known (0.97^150 < 1%): an update every batch
  entropy_coeff: 0.01               # without it a policy can collapse to a deterministic one early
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
