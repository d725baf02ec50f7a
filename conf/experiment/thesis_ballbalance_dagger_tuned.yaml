# @package _global_
# Ours against thesis Table 8's DAgger: ballbalance_dagger.yaml (16 envs, batch 512, 30 expert epochs,
# lr 3e-3; tuning history: docs/tuning.md) with the thesis's 1000 s budget. Pass algo.dataset=PATH.
defaults:
  - ballbalance_dagger
train:
  seconds: 1000                      # Table 8 budget (4.4)
  frames: 1000000000                 # never binds
