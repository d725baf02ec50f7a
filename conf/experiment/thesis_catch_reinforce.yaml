# @package _global_
# Thesis Table 6, REINFORCE on PyGame Catch (section 4.3; Algorithm 2 in section 3.3), as the thesis ran it.
defaults:
  - override /env: catch             # 4.3: 80x80 black-and-white frames, 3 actions, episodes end at +-25
  - override /algo: reinforce
  - override /network: cnn
env:
  num_envs: 1                        # 4.1/3.3: one agent, one env
  frame_stack: 3                     # 4.3: "80x80 image stacked by 3 frames"
algo:
  lr: 1.0e-4                         # 4.3: "learning rate of 1e-4 using Adam"
  gamma: 0.99                        # 4.3: "reward discount of 0.99"
  baseline: false                    # Algorithm 2: no baseline
  # Algorithm 2 updates after every episode; ours learns every steps_per_batch steps from the
  # episodes ended by then. Not in the thesis: our default 64.
  steps_per_batch: 64
  # not in the thesis (our defaults): normalize_advantage true, max_grad_norm 1.0, max_carry 4096
network:
  hidden: [512]                      # 4.3: "the layers architecture of (MNIH et al., 2015)": Nature convs + 512 ReLU
  activation: relu
train:
  seconds: 9000                      # Table 6 budget (4.3)
  frames: 1000000000                 # never binds
