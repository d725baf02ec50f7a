# @package _global_
# PPO tuned on the thesis's CartPole protocol (env=cartpole_seed, Table 5; scripts/bench_cartpole.py).
# Few envs: a window scores 750 only when every env's stream was perfect in it.
defaults:
  - override /env: cartpole_seed
  - override /algo: ppo
  - override /network: mlp
env:
  num_envs: 4
algo:
  lr: 2.5e-3
  steps_per_batch: 64
  minibatches: 1
