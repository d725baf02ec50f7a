# Atari 2600 games with the standard protocol (unified/envs/atari.py, docs/envs.md "Atari"): `env=atari env.game=Breakout`.
# Noop reset 30, fire on reset, frame skip 4 (max-pooled), 84x84 grayscale, frame stack 4, sticky actions 0.25 (v5;
# env.sticky_actions=0 for v4 NoFrameskip); episodic life and reward clipping for training only.
defaults:
  - /schema/env/atari@_here_
  - _self_
name: atari
game: Pong
num_envs: 8
frame_stack: 4
