# @package _global_
# GAIL with its BC warm start on BallBalance from a recorded dataset: pass algo.dataset=RUN_DIR/dataset.
# A small PPO learning rate keeps the warm-started policy (PPO's default 2.5e-3: 82, 89, 98, first 100
# at 224k frames). A longer warm start (30 epochs, batch 512, lr 3e-3: ~17 s) fits the start states
# better: with 10 epochs at batch 256, lr 1e-3 the policy dropped the ball from one of seed 0's 16
# first start states (first window 99.9; 98.0-98.4 before the warm start came ahead of the first
# interaction). Measured (scripts/bench_thesis.py --table 8 --tuned --algos dagger gail --seeds 3
# --seconds 60 --dataset <100k frames of the tuned PPO expert>, 16 envs): first window 100 in all
# three seeds (at 20.7 s), the next three or four 99.9-100, then 99.0-100 by 60 s (PPO at lr 3e-4 drifts
# off the warm start). PPO lr 1e-4 (the same bench with --algos gail): first window 100 on 3/3 seeds
# (20.8 s), and of the ~15 windows per seed in 60 s only 1, 0 and 4 below 100, the lowest 99.86.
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
