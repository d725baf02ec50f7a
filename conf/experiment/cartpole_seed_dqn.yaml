# @package _global_
# DQN on the thesis's CartPole protocol (env=cartpole_seed, Table 5; scripts/bench_cartpole.py)
# with the values tuned on CartPole-v1 (conf/experiment/cartpole_dqn.yaml).
defaults:
  - cartpole_dqn
  - override /env: cartpole_seed
metrics:
  target_return: null
