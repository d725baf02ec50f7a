# gymnasium's Pendulum-v1: swing a pendulum up and hold it (3 state values, 1 torque, 200 steps).
# Its frames are drawn with pygame, which this project does not install: state observations only.
defaults:
  - /schema/env/gym@_here_
  - _self_
name: pendulum
id: Pendulum-v1
num_envs: 16
