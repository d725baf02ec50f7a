# CartPole-v1 as batched torch ops (unified/envs/cartpole.py): +1 per step, 500-step limit.
defaults:
  - /schema/env/cartpole@_here_
  - _self_
name: cartpole
num_envs: 16
