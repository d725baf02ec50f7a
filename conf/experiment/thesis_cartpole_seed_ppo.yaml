# @package _global_
# Thesis Table 5, PPO on Gym CartPole (section 4.2; Algorithm 5 in section 3.3), as the thesis ran it.
defaults:
  - override /env: cartpole_seed     # 4.2: +1 per step, -50 at an episode's end, 200-step episodes
  - override /algo: ppo
  - override /network: mlp
env:
  num_envs: 1                        # 3.3: "the data samples are obtained by a single agent"
  frame_stack: 3                     # 4.2: "4-features input vector stacked by 3 time-steps"
algo:
  lr: 1.0e-4                         # 4.2: "learning rate of 1e-4 for the Critic and the Actor"
  gamma: 0.99                        # 4.2: "reward discount of 0.99 ... gamma of 0.99"
  lmbda: 0.95                        # 4.2: "lambda of 0.95"
  clip_epsilon: 0.15                 # 4.2: "epsilon of 0.15"
  steps_per_batch: 50                # 4.2: "batch size of 50" (Algorithm 5's buffer D: learn when full)
  minibatches: 1                     # Algorithm 5: each update uses the whole buffer
  epochs: 4                          # "number of updates": not in the thesis for PPO (our default)
  # not in the thesis (our defaults): normalize_advantage true, critic_coeff 0.5, entropy_coeff 0,
  # max_grad_norm 0.5; one Adam for actor and critic (same rate here, as in 4.2)
network:
  hidden: [256]                      # 4.2: "1 hidden fully connected layer with 256 units"
  activation: tanh                   # 4.2: "hyperbolic tangent non-linearity"
train:
  seconds: 150                       # Table 5 budget (4.2)
  frames: 1000000000                 # never binds
