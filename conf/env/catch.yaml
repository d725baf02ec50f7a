# The thesis's PyGame Catch (section 4.3) as batched torch ops (unified/envs/catch.py): 80x80
# black-and-white frames stacked over 3 steps, 3 actions, +1 / -1 per ball, episodes end at +-25.
defaults:
  - /schema/env/catch@_here_
  - _self_
name: catch
num_envs: 16
frame_stack: 3
