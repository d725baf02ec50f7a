# DDPG with target networks, soft updates, critic L2 weight decay and Ornstein-Uhlenbeck
# exploration (unified/algorithms/ddpg.py, off_policy.py; every field documented there). The defaults are the
# thesis's (4.4/4.5): actor lr 1e-4, critic lr 1e-3, gamma 0.99, replay 100k, batch 128, one
# update per env step; its networks are `network.hidden=[128,200] network.activation=relu`.
defaults:
  - /schema/algo/ddpg@_here_
  - _self_
