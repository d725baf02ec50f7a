# @package _global_
# Ours against thesis Table 10's GAIL on HalfCheetah-v5: 16 envs, the [256, 256] ReLU MLP of the SAC
# expert, a longer BC warm start (30 epochs over the dataset, lr 1e-3, gradients clipped at 10 rather
# than PPO's 0.5: ~50 s here) and a very small PPO learning rate (1e-5) so PPO keeps the warm start.
# Measured here (one seed, 150 s, eval.every=10000; algo.dataset: 100k frames of the SAC run of
# experiment=halfcheetah_sac, 96 episodes averaging 5407.9): greedy evaluations 5241 (96.9%) at the
# first, then 4852-5403 over the 36 evaluations (89.7-99.9%, median 5223; last 4905). PPO lr 3e-4
# (as ballbalance_gail): 3128, then 1371, 881, 639; lr 3e-5 (20 BC epochs, clip 10): best 5223
# (96.6%), drifting down to 525 by 143 s. GAIL here holds the warm start rather than improving on it.
# Pass algo.dataset=PATH.
defaults:
  - override /env: halfcheetah
  - override /algo: gail
  - override /network: mlp
env:
  num_envs: 16
algo:
  lr: 1.0e-5
  bc_epochs: 30
  max_grad_norm: 10.0
network:
  hidden: [256, 256]
  activation: relu
train:
  seconds: 13000                     # Table 10 budget (4.5)
  frames: 1000000000                 # never binds
