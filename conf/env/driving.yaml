# The thesis's CARLA driving task (section 4.6) rebuilt top-down on pymunk (unified/envs/driving.py):
# 84x84 grey frames stacked over 3 steps, 4 actions (accelerate, left, right, brake).
defaults:
  - /schema/env/driving@_here_
  - _self_
name: driving
num_envs: 8
frame_stack: 3
