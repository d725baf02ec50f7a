# @package _global_
# RL Zoo's PPO on HalfCheetah (hyperparams/ppo.yml, HalfCheetah-v3), on HalfCheetah-v5, normalised as its
# `normalize: true` (SB3 VecNormalize: observations and rewards, clip 10, gamma the algorithm's).
# ortho_init=False: our layers keep PyTorch's default init, as SB3's then do. Not mapped: SB3's Gaussian policy
# clipped to the bounds (ours is a TanhNormal, squashed into them);
# pi/vf net_arch [256, 256] each: our actor and critic are separate networks of network.hidden.
defaults:
  - override /env: halfcheetah
  - override /algo: ppo
  - override /network: mlp
env:
  num_envs: 1                        # n_envs: 1
  normalize_obs: true                # normalize: true
  normalize_reward: true
algo:
  steps_per_batch: 512               # n_steps: 512
  minibatches: 8                     # batch_size: 64 (= 512 / 8)
  epochs: 20                         # n_epochs: 20
  gamma: 0.98
  lmbda: 0.92                        # gae_lambda
  lr: 2.0633e-05                     # learning_rate
  entropy_coeff: 0.000401762         # ent_coef
  clip_epsilon: 0.1                  # clip_range
  max_grad_norm: 0.8
  critic_coeff: 0.58096              # vf_coef
network:
  hidden: [256, 256]                 # net_arch pi / vf
  activation: relu                   # activation_fn: nn.ReLU
  log_std_init: -2                   # log_std_init: -2 (one learned log std per action dimension)
train:
  frames: 1000000                    # RL Zoo's n_timesteps: 1e6
