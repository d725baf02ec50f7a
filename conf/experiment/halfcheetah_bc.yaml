# @package _global_
# Behaviour cloning on HalfCheetah-v5 from a recorded dataset (algo.dataset=RUN_DIR/dataset), with the
# SAC expert's [256, 256] ReLU MLP (results: docs/tuning.md).
defaults:
  - override /env: halfcheetah
  - override /algo: bc
  - override /network: mlp
env:
  num_envs: 16
network:
  hidden: [256, 256]
  activation: relu
