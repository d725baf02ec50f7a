# @package _global_
# Behaviour cloning on HalfCheetah-v5 from a recorded dataset (algo.dataset=RUN_DIR/dataset). Measured
# here (one seed, 16 envs, 90 s, eval.every=10000; 100k frames of the SAC run, 96 episodes averaging
# 5407.9): best greedy evaluation 5367 (99.2%), last 5192 (96.0%).
defaults:
  - override /env: halfcheetah
  - override /algo: bc
  - override /network: mlp
env:
  num_envs: 16
network:
  hidden: [256, 256]
  activation: relu
