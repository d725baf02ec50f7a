# The thesis's Unity 3DBall (section 4.4) rebuilt in MuJoCo (unified/envs/ballbalance.py):
# +0.1 per step on the platform, -1 when the ball falls, 1000 steps at most (best episode: 100).
defaults:
  - /schema/env/ballbalance@_here_
  - _self_
name: ballbalance
num_envs: 16
