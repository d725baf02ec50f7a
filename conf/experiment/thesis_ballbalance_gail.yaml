# @package _global_
# Thesis Table 8, GAIL (with its BC warm start) on Unity 3DBall (our MuJoCo rebuild) (section 4.4;
# Algorithm 7): the thesis's PPO (thesis_ballbalance_ppo.yaml) for the policy, and the GAIL values
# unified/algorithms/gail.py records from the thesis (discriminator lr 3e-4, BC warm start: 100 epochs,
# batch 256, lr 1e-4). Pass algo.dataset=PATH.
defaults:
  - override /env: ballbalance
  - override /algo: gail
  - override /network: mlp
env:
  num_envs: 1                        # 3.3: "a single agent"
algo:
  lr: 1.0e-4
  gamma: 0.995
  lmbda: 0.95
  clip_epsilon: 0.15
  steps_per_batch: 1024
  minibatches: 1
  epochs: 4
  disc_lr: 3.0e-4
  bc_warmstart: true
  bc_epochs: 100
  bc_batch_size: 256
  bc_lr: 1.0e-4
network:
  hidden: [128, 200]
  activation: tanh
train:
  seconds: 1000                      # Table 8 budget (4.4)
  frames: 1000000000                 # never binds
