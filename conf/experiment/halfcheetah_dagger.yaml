# @package _global_
# Standard DAgger on HalfCheetah-v5 (thesis Table 10's imitation setting): the learner is first fitted
# to a recorded dataset (algo.dataset=RUN_DIR/dataset), then the SAC expert (algo.expert=RUN_DIR, e.g.
# a run of experiment=halfcheetah_sac) labels every state the learner visits (results: docs/tuning.md).
defaults:
  - override /env: halfcheetah
  - override /algo: dagger
  - override /network: mlp
env:
  num_envs: 16
algo:
  batch_size: 512
  lr: 1.0e-3
  epochs: 4                          # learner epochs over the aggregate at each aggregation (every 10k interactions)
network:
  hidden: [256, 256]
  activation: relu
