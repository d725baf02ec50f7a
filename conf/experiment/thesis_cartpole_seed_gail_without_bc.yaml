# @package _global_
# Thesis Table 5, "GAIL w/o BC": thesis_cartpole_seed_gail.yaml without the behaviour-cloning warm start.
defaults:
  - thesis_cartpole_seed_gail
algo:
  bc_warmstart: false
train:
  seconds: 150                       # Table 5 budget (4.2)
  frames: 1000000000                 # never binds
