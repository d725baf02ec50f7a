# @package _global_
# Ours against thesis Table 5's GAIL: the values tuned on the seed-protocol CartPole (README, "Imitation
# learning": 4 envs, PPO lr 2.5e-3, 64-step batches, one minibatch, as cartpole_seed_ppo; the BC warm
# start's defaults, 10 epochs), with the thesis's 150 s budget (results: docs/tuning.md). Pass algo.dataset=PATH.
defaults:
  - override /env: cartpole_seed
  - override /algo: gail
  - override /network: mlp
env:
  num_envs: 4
algo:
  lr: 2.5e-3
  steps_per_batch: 64
  minibatches: 1
train:
  seconds: 150                       # Table 5 budget (4.2)
  frames: 1000000000                 # never binds
