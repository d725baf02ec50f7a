# Gym MuJoCo HalfCheetah (the thesis's section 4.5): 17 state values, 6 joint torques, 1000-step
# episodes. Pixels: `env=halfcheetah env.pixels=true` (84x84 grayscale frames).
defaults:
  - /schema/env/gym@_here_
  - _self_
name: halfcheetah
id: HalfCheetah-v5
num_envs: 16
