# @package _global_
# Ours against thesis Table 8's DDPG on BallBalance: the values tuned for DDPG on Pendulum-v1
# (conf/experiment/pendulum_ddpg.yaml), then, tuned here: one env, 4 updates per 16 frames, OU sigma 0.1
# and fast-moving targets (tau 0.1) (tuning history: docs/tuning.md).
defaults:
  - override /env: ballbalance
  - override /algo: ddpg
  - override /network: mlp
env:
  num_envs: 1                        # 16 frames per learning phase ...
algo:
  lr: 1.0e-3
  critic_lr: 2.0e-3
  steps_per_batch: 16
  updates_per_batch: 4               # ... 4 updates of 128: 32 replayed samples per frame
  batch_size: 128
  tau: 0.1                           # targets move a tenth of the way to the online networks per update
  critic_weight_decay: 1.0e-4        # a light L2 (the thesis's 1e-2 slowed Pendulum)
  learning_starts: 1000
  ou_sigma: 0.1
network:
  hidden: [128, 128]
  activation: relu
train:
  seconds: 1000                      # Table 8 budget (4.4)
  frames: 1000000000                 # never binds
