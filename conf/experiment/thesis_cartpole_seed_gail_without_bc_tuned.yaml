# @package _global_
# Ours against thesis Table 5's "GAIL w/o BC": thesis_cartpole_seed_gail_tuned.yaml without the warm start
# (results: docs/tuning.md).
defaults:
  - thesis_cartpole_seed_gail_tuned
algo:
  bc_warmstart: false
train:
  seconds: 150                       # Table 5 budget (4.2)
  frames: 1000000000                 # never binds
