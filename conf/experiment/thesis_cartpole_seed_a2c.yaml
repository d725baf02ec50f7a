# @package _global_
# Thesis Table 5, A2C on Gym CartPole (section 4.2; Algorithm 3 in section 3.3: an actor-critic
# learning from replayed single transitions), as the thesis ran it.
defaults:
  - override /env: cartpole_seed     # 4.2: +1 per step, -50 at an episode's end, 200-step episodes
  - override /algo: a2c
  - override /network: mlp
env:
  num_envs: 1                        # 4.1/3.3: one agent, one env
  frame_stack: 3                     # 4.2: "4-features input vector stacked by 3 time-steps"
algo:
  # 4.2: "1e-3 for the Critic and 1e-4 for the Actor". Our A2C trains actor and critic with one
  # Adam (critic_coeff 0.5 weighs the value loss), so only one rate: the actor's.
  lr: 1.0e-4
  gamma: 0.99                        # 4.2: "reward discount of 0.99"
  replay: true                       # Algorithm 3 / 4.2: "experience replay"
  buffer_size: 100000                # 4.2: "size 100k"
  batch_size: 50                     # 4.2: "batch size of 50"
  learning_starts: 500               # 4.2: "500 initial random steps"
  steps_per_batch: 1                 # Algorithm 3: one gradient step after every env step
  updates_per_batch: 1               # Algorithm 3
  # not in the thesis (our defaults): critic_coeff 0.5, entropy_coeff 0, max_grad_norm 0.5,
  # normalize_advantage false
network:
  hidden: [256]                      # 4.2: actor and critic "1 fully-connected hidden layer with 256 units"
  activation: relu                   # 4.2: "rectifier non-linearity"
train:
  seconds: 150                       # Table 5 budget (4.2)
  frames: 1000000000                 # never binds
