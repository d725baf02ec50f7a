# @package _global_
# PPO tuned on CartPole-v1 for wall-clock time to "the last 10 training episodes average 475"
# (scripts/bench_peers.py; README "Results"): big full-pass batches (16 envs x 128 steps, 2 minibatches of
# 1024) keep the per-frame cost low, a high learning rate with 10 epochs sharpens the policy fast (docs/tuning.md).
defaults:
  - override /env: cartpole
  - override /algo: ppo
  - override /network: mlp
env:
  num_envs: 16
algo:
  lr: 6.0e-3
  gamma: 0.98
  lmbda: 0.9
  steps_per_batch: 128
  epochs: 10
  minibatches: 2
  clip_epsilon: 0.2
  max_grad_norm: 1.0
metrics:
  target_return: 475
