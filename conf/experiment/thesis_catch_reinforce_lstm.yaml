# @package _global_
# Thesis Table 6, REINFORCE + LSTM on PyGame Catch (section 4.3), as the thesis ran it.
defaults:
  - override /env: catch             # 4.3: 80x80 black-and-white frames, 3 actions, episodes end at +-25
  - override /algo: reinforce
  - override /network: lstm
env:
  num_envs: 1                        # 4.1/3.3: one agent, one env
  frame_stack: 1                     # 4.3: the LSTM is added "to substitute the method of stacking frames"
algo:
  lr: 1.0e-4                         # 4.3: as REINFORCE, "1e-4 using Adam"
  gamma: 0.99                        # 4.3: "reward discount of 0.99"
  baseline: false                    # Algorithm 2: no baseline
  steps_per_batch: 64                # not in the thesis (our default), see thesis_catch_reinforce
network:
  # 4.3: "2 LSTM layers each with 128 units and 3 time-step cells after the convolutional and
  # fully connected layers". Ours: Nature convs -> LSTM -> head, so the thesis's fully connected
  # layer before the LSTM has no place here, and the LSTM sees whole sequences (not 3-step cells).
  hidden_size: 128                   # 4.3: "128 units"
  num_layers: 2                      # 4.3: "2 LSTM layers"
  hidden: []                         # the LSTM output goes straight to the softmax layer (as 4.3 reads)
  activation: relu
train:
  seconds: 9000                      # Table 6 budget (4.3)
  frames: 1000000000                 # never binds
