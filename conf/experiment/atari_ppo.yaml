# @package _global_
# RL Zoo's PPO on Atari (hyperparams/ppo.yml, `atari`: AtariWrapper, frame_stack 4, CnnPolicy), on env=atari
# (Pong by default; env.game=Breakout etc.). frames are agent steps (RL Zoo's n_timesteps), 4 emulator frames each.
# Not mapped: lin_2.5e-4 and lin_0.1 (RL Zoo anneals the learning rate and the clip range linearly to 0; unified's
# PPO keeps both constant), SB3's orthogonal init (our layers keep TorchRL's default init).
defaults:
  - override /env: atari
  - override /algo: ppo
  - override /network: cnn
env:
  num_envs: 8                        # n_envs: 8
  frame_stack: 4                     # frame_stack: 4
  backend: envpool                   # faster than gymnasium's vector env at 8 envs (docs/benchmarks.md, "Atari")
algo:
  steps_per_batch: 128               # n_steps: 128
  epochs: 4                          # n_epochs: 4
  minibatches: 4                     # batch_size: 256 (= 8 * 128 / 4)
  lr: 2.5e-4                         # learning_rate: lin_2.5e-4 (constant here)
  clip_epsilon: 0.1                  # clip_range: lin_0.1 (constant here)
  entropy_coeff: 0.01                # ent_coef: 0.01
  critic_coeff: 0.5                  # vf_coef: 0.5
  gamma: 0.99
  lmbda: 0.95                        # gae_lambda (SB3's default)
  max_grad_norm: 0.5                 # SB3's default
  shared_network: true               # CnnPolicy: one Nature CNN feature extractor for actor and critic
network:
  encoder: nature                    # NatureCNN
  hidden: [512]                      # features_dim: 512
eval:
  every: 100000
  episodes: 8                        # whole games, unclipped scores
  max_steps: 108000
checkpoint:
  every: 500000
train:
  frames: 10000000                   # n_timesteps: 1e7
