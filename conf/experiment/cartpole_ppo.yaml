# @package _global_
# PPO tuned on CartPole-v1 (tests/test_learning.py, scripts/bench_peers.py):
# eval return 475 within ~6-8k frames for seeds 0-2 (docs in README "Results").
defaults:
  - override /env: cartpole
  - override /algo: ppo
  - override /network: mlp
env:
  num_envs: 8
algo:
  lr: 1.0e-3
  steps_per_batch: 64
  minibatches: 2
metrics:
  target_return: 475
