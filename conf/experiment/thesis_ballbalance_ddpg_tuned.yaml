# @package _global_
# Ours against thesis Table 8's DDPG on BallBalance. UNTUNED here: the values tuned for DDPG on
# Pendulum-v1 (conf/experiment/pendulum_ddpg.yaml), with the OU noise scaled to this env's [-1, 1]
# actions (Pendulum: [-2, 2], sigma 0.5).
defaults:
  - override /env: ballbalance
  - override /algo: ddpg
  - override /network: mlp
env:
  num_envs: 4                        # 4 envs x 16 steps = 64 frames per learning phase ...
algo:
  lr: 1.0e-3
  critic_lr: 2.0e-3
  steps_per_batch: 16
  updates_per_batch: 32              # ... 32 updates of 128: 64 replayed samples per frame
  batch_size: 128
  tau: 0.005
  critic_weight_decay: 1.0e-4        # a light L2 (the thesis's 1e-2 slowed Pendulum)
  learning_starts: 1000
  ou_sigma: 0.25
network:
  hidden: [128, 128]
  activation: relu
train:
  seconds: 1000                      # Table 8 budget (4.4)
  frames: 1000000000                 # never binds
