# @package _global_
# Ours against thesis Table 5's "GAIL w/o BC": thesis_cartpole_seed_gail_tuned.yaml without the warm start
# (README: one seed reached 750 at 20k steps / 3.6 s).
defaults:
  - thesis_cartpole_seed_gail_tuned
algo:
  bc_warmstart: false
train:
  seconds: 150                       # Table 5 budget (4.2)
  frames: 1000000000                 # never binds
