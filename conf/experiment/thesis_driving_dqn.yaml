# @package _global_
# Thesis Table 11, DQL on CARLA (section 4.6; Algorithm 1 in section 3.3), as the thesis ran it,
# on our top-down rebuild of its driving task (unified/envs/driving.py).
# Memory: a 100k replay of 3x84x84 uint8 frames (observation and next observation) is ~4.2 GB.
defaults:
  - override /env: driving           # 4.6: 84x84 black-and-white frames, 4 actions
  - override /algo: dqn
  - override /network: cnn
env:
  num_envs: 1                        # 4.1/3.3: one agent, one env
  frame_stack: 3                     # 4.6: "84x84 black and white image stacked by 3 frames"
algo:
  lr: 5.0e-5                         # 4.6: "learning rate of 5e-5 using Adam"
  gamma: 0.99                        # 4.6: "reward discount of 0.99"
  buffer_size: 100000                # 4.6: "experience replay with size 100k"
  batch_size: 100                    # 4.6: "batch size of 100"
  learning_starts: 100               # 4.6: "100 initial random steps"
  steps_per_batch: 1                 # Algorithm 1: one gradient step after every env step
  updates_per_batch: 1               # Algorithm 1
  target_network: false              # 3.3: no target network
  exploration: dropout               # 4.6: "with the Bayesian method"
  dropout: 0.1                       # not in the thesis (our default)
  # 4.6's random-action probability 1 -> 0.05 "decreased in 5 environment episodes": used only
  # with algo.exploration=egreedy. Our episodes last at most 300 steps: 5 episodes <= 1500 frames.
  eps_start: 1.0                     # 4.6
  eps_end: 0.05                      # 4.6
  eps_frames: 1500                   # 4.6's 5 episodes, converted (ours)
  # not in the thesis (our defaults): max_grad_norm 10, loss_function l2
network:
  hidden: [512]                      # 4.6: "the same as the one described in (MNIH et al., 2015)": Nature convs + 512 ReLU
  activation: relu
train:
  seconds: 2300                      # 4.6 / Table 11: "a fixed period of 2300 seconds"
  frames: 1000000000                 # never binds
