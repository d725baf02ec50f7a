# Advantage Actor-Critic (unified/algorithms/a2c.py; every field documented there).
# algo.replay=true is the thesis's Algorithm 3: minibatches sampled from a replay buffer (network=mlp|cnn).
defaults:
  - /schema/algo/a2c@_here_
  - _self_
