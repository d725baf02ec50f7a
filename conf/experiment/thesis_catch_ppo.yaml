# @package _global_
# Thesis Table 6, PPO on PyGame Catch (section 4.3; Algorithm 5 in section 3.3), as the thesis ran it.
defaults:
  - override /env: catch             # 4.3: 80x80 black-and-white frames, 3 actions, episodes end at +-25
  - override /algo: ppo
  - override /network: cnn
env:
  num_envs: 1                        # 3.3: "a single agent"
  frame_stack: 3                     # 4.3: "80x80 image stacked by 3 frames"
algo:
  # 4.3: "1e-3 for the Critic and 5e-5 for the Actor". Our PPO steps actor and critic with one
  # Adam, so one rate: the actor's.
  lr: 5.0e-5
  # 4.3 gives "reward discount of 0.99" and "gamma of 0.995 and lambda of 0.95"; our GAE has one
  # discount for the TD errors and the advantage: the GAE gamma.
  gamma: 0.995
  lmbda: 0.95                        # 4.3
  clip_epsilon: 0.10                 # 4.3: "epsilon of 0.10"
  steps_per_batch: 50                # 4.3: "batch size of 50"
  minibatches: 1                     # Algorithm 5: updates on the whole buffer
  epochs: 4                          # not in the thesis (our default)
  # not in the thesis (our defaults): normalize_advantage true, critic_coeff 0.5, entropy_coeff 0, max_grad_norm 0.5
network:
  hidden: [512]                      # 4.3: "the layers architecture of (MNIH et al., 2015)" for actor and critic
  activation: relu
train:
  seconds: 9000                      # Table 6 budget (4.3)
  frames: 1000000000                 # never binds
