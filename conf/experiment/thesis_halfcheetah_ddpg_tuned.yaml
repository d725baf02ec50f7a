# @package _global_
# Ours against thesis Table 10's DDPG on HalfCheetah (thesis: 5396.9 at 911k steps, 12560.9 s): the re-tuned
# DDPG of Fujimoto et al. (2018, "our DDPG"): action at the critic's input, Adam 1e-3 for both networks, batch 100,
# tau 0.005, no critic weight decay, 10k random frames, one update per frame, N(0, 0.1) noise, [256, 256] ReLU.
defaults:
  - override /env: halfcheetah
  - override /algo: ddpg
  - override /network: mlp
env:
  num_envs: 4                        # 4 envs x 8 steps = 32 frames per learning phase ...
algo:
  lr: 1.0e-3
  critic_lr: 1.0e-3
  steps_per_batch: 8
  updates_per_batch: 32              # ... 32 updates of 100: one update per frame
  batch_size: 100
  buffer_size: 1000000
  tau: 0.005
  critic_weight_decay: 0.0
  critic_action_layer: 0
  learning_starts: 10000
  ou_theta: 1.0                      # theta * dt = 1: the OU step forgets its past, i.e. Gaussian noise
  ou_sigma: 0.1                      # N(0, 0.1), Fujimoto et al.'s
network:
  hidden: [256, 256]                 # for Fujimoto et al.'s 400-300: a cheaper update (docs/tuning.md)
  activation: relu
metrics:
  target_return: 5396.9
train:
  seconds: 13000                     # Table 10 budget (4.5)
  frames: 1000000000                 # never binds
