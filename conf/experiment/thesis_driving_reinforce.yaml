# @package _global_
# Thesis Table 11, REINFORCE on CARLA (section 4.6; Algorithm 2 in section 3.3), as the thesis ran
# it, on our top-down rebuild of its driving task (unified/envs/driving.py).
defaults:
  - override /env: driving           # 4.6: 84x84 black-and-white frames, 4 actions
  - override /algo: reinforce
  - override /network: cnn
env:
  num_envs: 1                        # 4.1/3.3: one agent, one env
  frame_stack: 3                     # 4.6: "stacked by 3 frames"
algo:
  lr: 5.0e-5                         # 4.6: "learning rate of 5e-5 using Adam"
  gamma: 0.99                        # 4.6: "reward discount of 0.99"
  baseline: false                    # Algorithm 2: no baseline
  # Algorithm 2 updates after every episode; ours every steps_per_batch steps from the episodes
  # ended by then. 300 = our episode limit, so each update holds at least one whole episode (ours).
  steps_per_batch: 300
  # not in the thesis (our defaults): normalize_advantage true, max_grad_norm 1.0
network:
  hidden: [512]                      # 4.6: "the layers architecture of (MNIH et al., 2015)"
  activation: relu
train:
  seconds: 2300                      # Table 11 budget (4.6)
  frames: 1000000000                 # never binds
