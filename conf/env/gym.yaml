# Any gymnasium id: `env=gym env.id=Acrobot-v1`.
defaults:
  - /schema/env/gym@_here_
  - _self_
name: gym_${.id}  # run folders and tables name the gymnasium id
id: CartPole-v1
num_envs: 16
