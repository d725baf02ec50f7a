# @package _global_
# DAgger (thesis variant) on BallBalance from a recorded dataset: pass algo.dataset=RUN_DIR/dataset.
# Larger, faster supervised steps than the thesis's (batch 32, lr 1e-4), and 30 expert epochs: with 10
# the expert network dropped the ball from one of seed 0's 16 first start states (the PPO expert does
# not), so the first window was 99.9 (98.5-98.9 before the expert network was trained ahead of the
# first interaction). Measured (scripts/bench_thesis.py --table 8 --tuned --algos dagger gail --seeds 3
# --seconds 60 --dataset <100k frames of the tuned PPO expert>, 16 envs): first window 100 in all
# three seeds (at 20.7-21.5 s, ~17 s of it the expert network's training), later windows 99.9-100.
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
