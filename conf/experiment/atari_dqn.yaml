# @package _global_
# RL Zoo's DQN on Atari (hyperparams/dqn.yml, `atari`: Nature DQN, AtariWrapper, frame_stack 4, CnnPolicy), on
# env=atari (Pong by default). frames are agent steps (RL Zoo's n_timesteps), 4 emulator frames each. The replay
# buffer stores each frame once (unified/algorithms/frame_storage.py): 100k transitions of 4x84x84 take ~0.8 GB.
defaults:
  - override /env: atari
  - override /algo: dqn
  - override /network: cnn
env:
  num_envs: 1                        # n_envs: 1
  frame_stack: 4                     # frame_stack: 4
  backend: gymnasium                 # envpool does not win at 1 env (docs/benchmarks.md, "Atari")
algo:
  buffer_size: 100000                # buffer_size: 100000
  lr: 1.0e-4                         # learning_rate: 1e-4
  batch_size: 32                     # batch_size: 32
  learning_starts: 100000            # learning_starts: 100000
  steps_per_batch: 4                 # train_freq: 4
  updates_per_batch: 1               # gradient_steps: 1
  target_update_interval: 250        # target_update_interval: 1000 env steps = 250 gradient steps (ours counts those)
  eps_start: 1.0
  eps_end: 0.01                      # exploration_final_eps: 0.01
  eps_frames: 1000000                # exploration_fraction: 0.1 of 1e7
  gamma: 0.99
  loss_function: smooth_l1           # SB3's DQN: Huber loss
  max_grad_norm: 10.0                # SB3's default
network:
  encoder: nature
  hidden: [512]
eval:
  every: 250000
  episodes: 8
  max_steps: 108000
checkpoint:
  every: 500000
train:
  frames: 10000000                   # n_timesteps: 1e7
