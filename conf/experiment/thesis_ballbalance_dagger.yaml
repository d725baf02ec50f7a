# @package _global_
# Thesis Table 8, DAgger on Unity 3DBall (our MuJoCo rebuild) (section 3.3, Algorithm 6; 4.4), with the thesis's
# values as unified/algorithms/dagger.py records them, the expert network's epochs ours (20), and its BallBalance
# network (128 and 200 tanh units). Slow here: each 100-epoch update takes minutes. Pass algo.dataset=PATH.
defaults:
  - override /env: ballbalance
  - override /algo: dagger
  - override /network: mlp
env:
  num_envs: 1                        # 3.3: "a single agent"
algo:
  lr: 1.0e-4
  batch_size: 32
  aggregate_every: 10000
  epochs: 100
  beta: 0.5
network:
  hidden: [128, 200]
  activation: tanh
train:
  seconds: 1000                      # Table 8 budget (4.4)
  frames: 1000000000                 # never binds
