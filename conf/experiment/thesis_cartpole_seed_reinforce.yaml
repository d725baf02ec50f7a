# @package _global_
# Thesis Table 5, REINFORCE on Gym CartPole (section 4.2; Algorithm 2 in section 3.3), as the thesis ran it.
defaults:
  - override /env: cartpole_seed     # 4.2: +1 per step, -50 at an episode's end, 200-step episodes
  - override /algo: reinforce
  - override /network: mlp
env:
  num_envs: 1                        # 4.1/3.3: one agent, one env
  frame_stack: 3                     # 4.2: "4-features input vector stacked by 3 time-steps"
algo:
  lr: 1.0e-4                         # 4.2: "learning rate of 1e-4 using Adam"
  gamma: 0.99                        # 4.2: "reward discount of 0.99"
  baseline: false                    # Algorithm 2: L = G_t grad log pi, no baseline
  # Algorithm 2 updates at the end of every episode. Ours learns, every steps_per_batch steps, from
  # every episode that has ended by then (exact Monte Carlo returns, unified/algorithms/reinforce.py);
  # 200 = the episode limit, so each update holds at least one whole episode (ours, not in the thesis).
  steps_per_batch: 200
  # not in the thesis (our defaults): normalize_advantage true, max_grad_norm 1.0
network:
  hidden: [512]                      # 4.2: "1 fully-connected hidden layer with 512 units"
  activation: relu                   # 4.2: "rectifier nonlinearity"; softmax output (Categorical)
train:
  seconds: 150                       # Table 5 budget (4.2)
  frames: 1000000000                 # never binds
