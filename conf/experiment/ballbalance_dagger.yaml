# @package _global_
# DAgger (thesis variant) on BallBalance from a recorded dataset: pass algo.dataset=RUN_DIR/dataset.
# Larger, faster supervised steps than the thesis's (batch 32, lr 1e-4): measured here (one seed,
# 16 envs, 100k frames of the tuned PPO expert) the first window scored 98.8 and every later one 100.
defaults:
  - override /env: ballbalance
  - override /algo: dagger
  - override /network: mlp
env:
  num_envs: 16
algo:
  batch_size: 512
  expert_epochs: 10
  lr: 3.0e-3
