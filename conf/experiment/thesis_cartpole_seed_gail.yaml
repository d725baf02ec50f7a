# @package _global_
# Thesis Table 5, GAIL (with its behaviour-cloning warm start) on Gym CartPole (section 4.2; Algorithm 7): the
# thesis's values where unified/algorithms/gail.py records them, its PPO's (thesis_cartpole_seed_ppo.yaml) for
# the policy. Pass algo.dataset=PATH (scripts/bench_thesis.py records one from our own PPO expert, 100k interactions).
# No frame stack: the demonstrations are single observations (the expert, cartpole_seed_ppo, has none).
defaults:
  - override /env: cartpole_seed
  - override /algo: gail
  - override /network: mlp
env:
  num_envs: 1                        # 3.3: "a single agent"
algo:
  lr: 1.0e-4                         # the thesis's PPO (4.2)
  gamma: 0.99
  lmbda: 0.95
  clip_epsilon: 0.15
  steps_per_batch: 50
  minibatches: 1
  epochs: 4
  disc_lr: 3.0e-4
  bc_warmstart: true
  bc_epochs: 100
  bc_batch_size: 256
  bc_lr: 1.0e-4
network:
  hidden: [256]
  activation: tanh
train:
  seconds: 150                       # Table 5 budget (4.2)
  frames: 1000000000                 # never binds
