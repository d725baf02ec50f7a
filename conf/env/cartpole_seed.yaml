# The thesis's CartPole protocol (section 4.2): 200-step limit, +1 per step, -50 when an episode
# ends, so a perfect 1000-step window scores 750.
defaults:
  - /schema/env/cartpole@_here_
  - _self_
name: cartpole_seed
num_envs: 16
max_steps: 200
end_penalty: -50.0
