# @package _global_
# SAC on HalfCheetah-v5 with the SAC paper's values (Haarnoja et al. 2018, Table 1: Adam 3e-4, batch 256,
# [256, 256] ReLU, tau 0.005, one gradient step per env step, a 1M buffer) and 5000 random frames first.
# Target: the thesis's best RL result on HalfCheetah (DDPG, 5397, Table 10) within an hour on 2 CPU cores.
defaults:
  - override /env: halfcheetah
  - override /algo: sac
  - override /network: mlp
env:
  num_envs: 4                        # with 4 updates per batch: one update per frame, the per-call cost once per 4 frames
algo:
  lr: 3e-4
  critic_lr: 3e-4
  alpha_lr: 3e-4
  steps_per_batch: 1
  updates_per_batch: 4
  batch_size: 256
  buffer_size: 1000000
  tau: 0.005
  learning_starts: 5000
network:
  hidden: [256, 256]
  activation: relu
metrics:
  target_return: 5397
train:
  frames: 1000000                    # the hour binds first (the default 100k frames stop a run short of the target)
  seconds: 3600
