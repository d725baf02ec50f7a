# @package _global_
# GAIL with its BC warm start on BallBalance from a recorded dataset: pass algo.dataset=RUN_DIR/dataset.
# A longer warm start (30 epochs, batch 512, lr 3e-3) fits the start states better, and a small PPO
# learning rate keeps the warm-started policy (tuning history: docs/tuning.md).
defaults:
  - override /env: ballbalance
  - override /algo: gail
  - override /network: mlp
env:
  num_envs: 16
algo:
  lr: 1.0e-4
  bc_epochs: 30
  bc_batch_size: 512
  bc_lr: 3.0e-3
