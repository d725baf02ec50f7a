# @package _global_
# REINFORCE (with a learned baseline) tuned on CartPole-v1 (tests/test_algos_onpolicy.py; results: docs/tuning.md).
defaults:
  - override /env: cartpole
  - override /algo: reinforce
  - override /network: mlp
env:
  num_envs: 16
algo:
  lr: 3.0e-3
  steps_per_batch: 64
metrics:
  target_return: 475
