# PPO, clipped objective with GAE (unified/algorithms/ppo.py; every field documented there).
defaults:
  - /schema/algo/ppo@_here_
  - _self_
