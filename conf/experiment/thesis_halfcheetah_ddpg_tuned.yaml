# @package _global_
# Ours against thesis Table 10's DDPG on HalfCheetah. UNTUNED (13000 s budget): close to the
# re-tuned DDPG of Fujimoto et al. (2018, "our DDPG"): 256-unit ReLU layers, action at the critic's
# input, tau 0.005, no critic weight decay, 10k random frames, one update per frame.
defaults:
  - override /env: halfcheetah
  - override /algo: ddpg
  - override /network: mlp
env:
  num_envs: 4                        # 4 envs x 8 steps = 32 frames per learning phase ...
algo:
  lr: 3.0e-4
  critic_lr: 3.0e-4
  steps_per_batch: 8
  updates_per_batch: 32              # ... 32 updates of 256: one update per frame
  batch_size: 256
  buffer_size: 1000000
  tau: 0.005
  critic_weight_decay: 0.0
  critic_action_layer: 0
  learning_starts: 10000
  ou_sigma: 0.1                      # Fujimoto et al. used Gaussian N(0, 0.1); the closest OU scale
network:
  hidden: [256, 256]
  activation: relu
train:
  seconds: 13000                     # Table 10 budget (4.5)
  frames: 1000000000                 # never binds
