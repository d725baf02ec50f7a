# Bit flipping (unified/envs/bitflip.py), SB3's BitFlippingEnv: N random bits to turn into all ones, one flip per
# step, reward -1 until solved; dict observations and compute_reward for algo.her=true (DQN).
defaults:
  - /schema/env/bitflip@_here_
  - _self_
name: bitflip
bits: 8
num_envs: 4
