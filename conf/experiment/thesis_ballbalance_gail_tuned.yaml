# @package _global_
# Ours against thesis Table 8's GAIL: ballbalance_gail.yaml (16 envs, 30 BC epochs, PPO lr 1e-4 so PPO
# keeps the warm start; tuning history: docs/tuning.md) with the thesis's 1000 s budget. Pass algo.dataset=PATH.
defaults:
  - ballbalance_gail
train:
  seconds: 1000                      # Table 8 budget (4.4)
  frames: 1000000000                 # never binds
