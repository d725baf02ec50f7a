# @package _global_
# A2C (on-policy, 16-step returns) tuned on CartPole-v1 (tests/test_algos_onpolicy.py; results: docs/tuning.md).
defaults:
  - override /env: cartpole
  - override /algo: a2c
  - override /network: mlp
env:
  num_envs: 16
algo:
  lr: 3.0e-3
  steps_per_batch: 16
metrics:
  target_return: 475
