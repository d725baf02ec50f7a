# @package _global_
# Thesis Table 11, PPO on CARLA (section 4.6; Algorithm 5 in section 3.3), as the thesis ran it,
# on our top-down rebuild of its driving task (unified/envs/driving.py).
defaults:
  - override /env: driving           # 4.6: 84x84 black-and-white frames, 4 actions
  - override /algo: ppo
  - override /network: cnn
env:
  num_envs: 1                        # 3.3: "a single agent"
  frame_stack: 3                     # 4.6: "stacked by 3 frames"
algo:
  # 4.6: "1e-4 for the Critic and 5e-5 for the Actor"; one Adam for both here: the actor's rate.
  lr: 5.0e-5
  gamma: 0.99                        # 4.6: "reward discount of 0.99 ... gamma of 0.99"
  lmbda: 0.95                        # 4.6: "lambda of 0.95"
  clip_epsilon: 0.10                 # 4.6: "epsilon of 0.10"
  steps_per_batch: 100               # 4.6: "batch size of 100"
  minibatches: 1                     # Algorithm 5: updates on the whole buffer
  epochs: 4                          # not in the thesis (our default)
  # not in the thesis (our defaults): normalize_advantage true, critic_coeff 0.5, entropy_coeff 0, max_grad_norm 0.5
network:
  hidden: [512]                      # 4.6: "the layers architecture of (MNIH et al., 2015)" for actor and critic
  activation: relu
train:
  seconds: 2300                      # Table 11 budget (4.6)
  frames: 1000000000                 # never binds
