# @package _global_
# SAC + HER on gymnasium-robotics' FetchPush-v4 with RL Zoo's FetchPush values (hyperparams/tqc.yml, FetchPush-v1,
# the Zoo's HER setting for this task; TQC is SAC with distributional critics, SAC here): HER future with 4 goals,
# Adam 1e-3, batch 2048, gamma 0.95, tau 0.05, [512, 512, 512] ReLU networks, a 1M buffer, 1M frames.
# Not mapped: TQC's truncated quantile critics. FetchPush needs far more frames than FetchReach (docs/benchmarks.md).
defaults:
  - override /env: robotics
  - override /algo: sac
env:
  name: fetchpush
  id: FetchPush-v4
  num_envs: 1
algo:
  her: true
  her_k: 4
  her_strategy: future
  lr: 1e-3
  critic_lr: 1e-3
  alpha_lr: 1e-3
  gamma: 0.95
  tau: 0.05
  batch_size: 2048
  buffer_size: 1000000
  learning_starts: 1000
  steps_per_batch: 1
  updates_per_batch: 1
network:
  hidden: [512, 512, 512]
  activation: relu
eval:
  episodes: 10
train:
  frames: 1000000                    # n_timesteps: 1e6
