# @package _global_
# Ours against thesis Table 8's DDPG on BallBalance: the values tuned for DDPG on Pendulum-v1
# (conf/experiment/pendulum_ddpg.yaml), then, tried here on seed 0 (scripts/bench_thesis.py --table 8
# --tuned --algos ddpg --seconds 40): one env (a window of 100 needs every stream perfect, and
# exploring envs drop the ball now and then), 4 updates per 16 frames, OU sigma 0.1 (0.25: best
# window 98.9). 3/3 seeds reach 100 at 11k-18k frames, median 25.4 s (README.md; 24.2 s before
# FastDDPGLoss, which agrees with DDPGLoss to float rounding, not bit for bit, so the seeds run
# differently). Worse: 3 updates per 16 frames, batch 64.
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
  tau: 0.005
  critic_weight_decay: 1.0e-4        # a light L2 (the thesis's 1e-2 slowed Pendulum)
  learning_starts: 1000
  ou_sigma: 0.1
network:
  hidden: [128, 128]
  activation: relu
train:
  seconds: 1000                      # Table 8 budget (4.4)
  frames: 1000000000                 # never binds
