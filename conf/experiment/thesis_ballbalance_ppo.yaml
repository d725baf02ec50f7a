# @package _global_
# Thesis Table 8, PPO on Unity 3DBall (our MuJoCo rebuild) (section 4.4; Algorithm 5 in section 3.3), as the thesis ran it.
defaults:
  - override /env: ballbalance
  - override /algo: ppo
  - override /network: mlp
env:
  num_envs: 1                        # 3.3: "a single agent" (4.4: 8 state values, 2 continuous actions, +0.1 per step, -1 on a fall)
algo:
  lr: 1.0e-4                         # 4.4: "1e-4 for the Critic and the Actor using Adam"
  # 4.4 gives "gamma of 0.995 and lambda of 0.95" and "reward discount of 0.99"; our GAE has one
  # discount for the TD errors and the advantage: the GAE gamma.
  gamma: 0.995
  lmbda: 0.95                        # 4.4
  clip_epsilon: 0.15                 # 4.4: "an epsilon of 0.15"
  steps_per_batch: 1024              # 4.4: "batch size of 1024"
  minibatches: 1                     # Algorithm 5: updates on the whole buffer
  epochs: 4                          # not in the thesis (our default)
  # not in the thesis (our defaults): normalize_advantage true, critic_coeff 0.5, entropy_coeff 0,
  # max_grad_norm 0.5; the policy is a TanhNormal (4.4/4.5: "a mean and a standard deviation")
network:
  hidden: [128, 200]                 # 4.4: "hidden layers with 128 and 200 units"
  activation: tanh                   # 4.4: "hyperbolic tangent activation function"
train:
  seconds: 1000                      # 4.4 / Table 8: "a fixed period of 1000 seconds"
  frames: 1000000000                 # never binds
