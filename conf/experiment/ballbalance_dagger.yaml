# @package _global_
# DAgger (thesis variant) on BallBalance from a recorded dataset: pass algo.dataset=RUN_DIR/dataset.
# Larger, faster supervised steps than the thesis's (batch 32, lr 1e-4) and 30 expert epochs, so that the
# expert network keeps the ball up from the first window (tuning history: docs/tuning.md).
defaults:
  - override /env: ballbalance
  - override /algo: dagger
  - override /network: mlp
env:
  num_envs: 16
algo:
  batch_size: 512
  expert_epochs: 30
  lr: 3.0e-3
