# @package _global_
# Thesis Table 5, DQL on Gym CartPole (section 4.2; Algorithm 1 in section 3.3), as the thesis ran it.
# scripts/bench_thesis.py --table 5 runs it; thesis_cartpole_seed_dqn_tuned is ours.
defaults:
  - override /env: cartpole_seed     # 4.2: +1 per step, -50 at an episode's end, 200-step episodes
  - override /algo: dqn
  - override /network: mlp
env:
  num_envs: 1                        # 4.1/3.3: one agent, one env
  frame_stack: 3                     # 4.2: "4-features input vector stacked by 3 time-steps"
algo:
  lr: 1.0e-4                         # 4.2: "learning rate of 1e-4 using Adam"
  gamma: 0.99                        # 4.2: "reward discount of 0.99"
  buffer_size: 100000                # 4.2: "experience replay with size 100k"
  batch_size: 50                     # 4.2: "batch size of 50"
  learning_starts: 500               # 4.2: "500 initial random steps"
  steps_per_batch: 1                 # Algorithm 1: one gradient step after every env step
  updates_per_batch: 1               # Algorithm 1
  target_network: false              # 3.3: "absence of the auxiliary Target ANN"
  exploration: dropout               # 3.3/4.2: the "Bayesian" method (greedy action, dropout active while acting)
  dropout: 0.1                       # not in the thesis (our default)
  # 4.2 also gives a random-action probability from 1 to 0.05 "decreased in 20 environment
  # episodes"; our DQN explores with dropout *or* epsilon-greedy, not both. These take effect with
  # algo.exploration=egreedy; 20 episodes read as ~4000 frames (at most 200 steps each).
  eps_start: 1.0                     # 4.2
  eps_end: 0.05                      # 4.2
  eps_frames: 4000                   # 4.2's 20 episodes, converted (ours)
  # not in the thesis (our defaults): max_grad_norm 10, loss_function l2
network:
  hidden: [512]                      # 4.2: "1 fully connected hidden layer with 512 units"
  activation: relu                   # 4.2: "rectifier non-linearity"
train:
  seconds: 150                       # 4.2 / Table 5: "trained during a fixed period of 150 seconds"
  frames: 1000000000                 # never binds: the wall clock ends the run
