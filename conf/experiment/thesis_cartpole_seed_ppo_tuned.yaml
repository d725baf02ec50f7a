# @package _global_
# Ours against thesis Table 5's PPO: the values tuned on the seed-protocol CartPole
# (conf/experiment/cartpole_seed_ppo.yaml: 4 envs, lr 2.5e-3, 64-step batches, one minibatch,
# the default [64, 64] tanh MLP, no frame stack), with the thesis's 150 s budget.
defaults:
  - cartpole_seed_ppo
train:
  seconds: 150                       # Table 5 budget (4.2), for a like-for-like wall clock
  frames: 1000000000                 # never binds
