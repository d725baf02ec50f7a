# @package _global_
# Ours against thesis Table 5's DQL: the values of conf/experiment/cartpole_seed_dqn.yaml (tuned on
# CartPole-v1: 8 envs, ReLU [128, 128], 16 updates of 256 per 128 frames, hard target update every
# 5 updates, epsilon-greedy over 8000 frames), with the thesis's 150 s budget.
defaults:
  - cartpole_seed_dqn
train:
  seconds: 150                       # Table 5 budget (4.2)
  frames: 1000000000                 # never binds
