# @package _global_
# GAIL with its BC warm start on BallBalance from a recorded dataset: pass algo.dataset=RUN_DIR/dataset.
# A small PPO learning rate keeps the warm-started policy: measured here (one seed, 16 envs, 100k
# frames of the tuned PPO expert) the first window scored 98.1 and the next twenty 99.9-100
# (PPO's default 2.5e-3: 82, 89, 98, first 100 at 224k frames).
defaults:
  - override /env: ballbalance
  - override /algo: gail
  - override /network: mlp
env:
  num_envs: 16
algo:
  lr: 3.0e-4
