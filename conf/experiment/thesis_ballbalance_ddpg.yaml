# @package _global_
# Thesis Table 8, DDPG on Unity 3DBall (our MuJoCo rebuild) (section 4.4; Algorithm 4 in section 3.3), as the thesis ran it.
defaults:
  - override /env: ballbalance
  - override /algo: ddpg
  - override /network: mlp
env:
  num_envs: 1                        # 4.4: one platform / one robot, one env (4.4: 8 state values, 2 continuous actions, +0.1 per step, -1 on a fall)
algo:
  lr: 1.0e-4                         # 4.4: "1e-4 for the Actor using Adam"
  critic_lr: 1.0e-3                  # 4.4: "learning rate of 1e-3 for the Critic"
  gamma: 0.99                        # 4.4: "reward discount of 0.99"
  buffer_size: 100000                # 4.4: "experience replay with size 100k"
  batch_size: 128                    # 4.4: "batch size of 128"
  steps_per_batch: 1                 # Algorithm 4: one gradient step after every env step
  updates_per_batch: 1               # Algorithm 4
  critic_action_layer: 1             # 4.4: "concatenation of actions in the second hidden layer of the Critic"
  # 4.4: "the L2 weight decay ... as in (LILLICRAP et al., 2015)": the value is Lillicrap's 1e-2
  critic_weight_decay: 1.0e-2
  # 4.4: "the Ornstein-Uhlenbeck process described in (LILLICRAP et al., 2015)": theta 0.15, sigma 0.2
  ou_theta: 0.15
  ou_sigma: 0.2
  # 4.4: "as in (LILLICRAP et al., 2015)": soft target updates; tau 0.001 is Lillicrap's (the thesis gives no value)
  tau: 0.001
  # not in the thesis (our defaults): learning_starts 1000 random frames, ou_dt 1.0, no gradient clip, loss l2
network:
  hidden: [128, 200]                 # 4.4: "the number of units of the hidden layers was 128 and 200"
  activation: relu                   # 4.4: Lillicrap et al.'s architecture (rectified units)
train:
  seconds: 1000                      # 4.4 / Table 8: "a fixed period of 1000 seconds"
  frames: 1000000000                 # never binds
