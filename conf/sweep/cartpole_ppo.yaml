# @package _global_
# Optuna over PPO's learning rate, clip range and epochs on the thesis's CartPole, 20 trials of 3 seeds, each
# trial scored by its seeds' mean best evaluation return:
#   unified-run -m sweep=cartpole_ppo                          (docs/sweeps.md)
#   unified-run -m sweep=cartpole_ppo hydra.sweep.dir=SWEEP     continues that study (the same command)
defaults:
  - override /hydra/sweeper: optuna_study
  - override /env: cartpole_seed
  - override /algo: ppo
  - override /network: mlp
objective: eval.max_episode_return
objective_direction: maximize
trial:
  seeds: 3
  aggregate: mean
env:
  num_envs: 4
algo:
  steps_per_batch: 64
  minibatches: 1
train:
  frames: 50000
eval:
  every: 5000
progress: log
hydra:
  sweeper:
    n_trials: 20
    sampler:
      seed: 0
    params:
      algo.lr: tag(log, interval(3e-4, 1e-2))
      algo.clip_epsilon: interval(0.1, 0.3)
      algo.epochs: range(2, 10)
