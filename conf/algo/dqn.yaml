# DQN with replay and an optional target network (unified/algorithms/dqn.py).
# algo.exploration=dropout is the thesis's "Bayesian" exploration; algo.target_network=false its variant.
defaults:
  - /schema/algo/dqn@_here_
  - _self_
