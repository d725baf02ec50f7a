# @package _global_
# Thesis Table 6, DQL on PyGame Catch (section 4.3; Algorithm 1 in section 3.3), as the thesis ran it.
# Memory: a 100k replay of 3x80x80 uint8 frames (observation and next observation) is ~4 GB.
defaults:
  - override /env: catch             # 4.3: 80x80 black-and-white frames, 3 actions, episodes end at +-25
  - override /algo: dqn
  - override /network: cnn
env:
  num_envs: 1                        # 4.1/3.3: one agent, one env
  frame_stack: 3                     # 4.3: "80x80 image stacked by 3 frames"
algo:
  lr: 1.0e-4                         # 4.3: "learning rate of 1e-4 using Adam"
  gamma: 0.99                        # 4.3: "reward discount of 0.99"
  buffer_size: 100000                # 4.3: "experience replay with size 100k"
  batch_size: 512                    # 4.3: "batch size of 512"
  learning_starts: 500               # 4.3: "500 initial random steps"
  steps_per_batch: 1                 # Algorithm 1: one gradient step after every env step
  updates_per_batch: 1               # Algorithm 1
  target_network: false              # 3.3: no target network
  exploration: dropout               # 4.3: "the Bayesian method described in Section 3.3"
  dropout: 0.1                       # not in the thesis (our default)
  # 4.3's random-action probability 1 -> 0.05 "decreased in 20 environment episodes": used only
  # with algo.exploration=egreedy (ours explores one way or the other). A random Catch episode
  # lasts ~1500 steps (38 per ball until the score reaches -25), so 20 episodes ~ 30000 frames.
  eps_start: 1.0                     # 4.3
  eps_end: 0.05                      # 4.3
  eps_frames: 30000                  # 4.3's 20 episodes, converted (ours)
  # not in the thesis (our defaults): max_grad_norm 10, loss_function l2
network:
  # 4.3: "the same as the one described in (MNIH et al., 2015), but with the last hidden layers
  # using 256 units": Nature conv stack (32x8x8/4, 64x4x4/2, 64x3x3/1), then 256 ReLU units
  hidden: [256]
  activation: relu
train:
  seconds: 9000                      # 4.3 / Table 6: "a fixed period of 9000 seconds"
  frames: 1000000000                 # never binds
