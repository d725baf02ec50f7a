# @package _global_
# Ours against thesis Table 8's DDPG on BallBalance: the values tuned for DDPG on Pendulum-v1
# (conf/experiment/pendulum_ddpg.yaml), then, tried here (scripts/bench_thesis.py --table 8 --tuned
# --algos ddpg --seconds 40 --stop-at-max): one env (a window of 100 needs every stream perfect, and
# exploring envs drop the ball now and then), 4 updates per 16 frames, OU sigma 0.1 (0.25: best
# window 98.9), and fast-moving targets: frames to the first window of 100 on seeds 0 / 1 / 2 were
# 15k / 11k / 18k at tau 0.005, 11k / 11k / 11k at 0.01, 7k / 6k / 7k at 0.02, 5k each at 0.05 and
# 4k each at 0.1 and 0.2 (the first 1k are random actions): 3/3 at a median 5.3 s (README.md).
# Worse at tau 0.005: 3 updates per 16 frames, batch 64, learning_starts 500, OU sigma 0.2, lr 2e-3.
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
