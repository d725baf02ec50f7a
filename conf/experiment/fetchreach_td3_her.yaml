# @package _global_
# TD3 + HER on FetchReach-v4 with the values of RL Zoo's SAC + HER (hyperparams/sac.yml, FetchReach-v1):
# HER future with 4 goals per real one, Adam 1e-3, batch 256, gamma 0.95, one gradient step per env step
# after 1000 random frames, a 1M buffer, [64, 64] ReLU networks, 20k frames.
# Not mapped: normalize: true (SB3's VecNormalize also normalises the goals; env.normalize_obs only "observation").
defaults:
  - override /env: robotics
  - override /algo: td3
env:
  name: fetchreach
  id: FetchReach-v4
  num_envs: 1                        # n_envs: 1
algo:
  her: true
  her_k: 4                           # n_sampled_goal: 4
  her_strategy: future               # goal_selection_strategy: future
  lr: 1e-3                           # learning_rate (actor and critic)
  critic_lr: 1e-3
  gamma: 0.95
  batch_size: 256
  buffer_size: 1000000
  learning_starts: 1000
  steps_per_batch: 1                 # train_freq: 1
  updates_per_batch: 1               # gradient_steps: 1
  tau: 0.005
network:
  hidden: [64, 64]                   # net_arch: [64, 64]
  activation: relu
eval:
  episodes: 10
train:
  frames: 20000                      # n_timesteps: 2e4
