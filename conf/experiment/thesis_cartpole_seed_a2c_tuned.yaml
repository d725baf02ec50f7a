# @package _global_
# Ours against thesis Table 5's A2C: the values of conf/experiment/cartpole_a2c.yaml (tuned on
# CartPole-v1, not on this 200-step / -50 protocol: on-policy, 16 envs x 16-step returns, lr 3e-3),
# on the thesis's CartPole, with its 150 s budget.
defaults:
  - cartpole_a2c
  - override /env: cartpole_seed
metrics:
  target_return: null                # CartPole-v1's 475 means nothing under the -50 end penalty
train:
  seconds: 150                       # Table 5 budget (4.2)
  frames: 1000000000                 # never binds
