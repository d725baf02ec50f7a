# @package _global_
# Standard DAgger on HalfCheetah-v5 (thesis Table 10's imitation setting): the learner is first fitted
# to a recorded dataset (algo.dataset=RUN_DIR/dataset), then the SAC expert (algo.expert=RUN_DIR, e.g.
# a run of experiment=halfcheetah_sac) labels every state the learner visits. Measured here (one seed,
# 16 envs, 120 s, eval.every=10000; dataset: 100k frames of the SAC run, 96 episodes averaging 5407.9):
# greedy evaluations 3460, 3932, 4415, 4864, 5377 (99.4%) by 60k frames / 44 s, best 5463 (101.0%),
# last 5285 (97.7%). The thesis variant (no algo.expert: an expert network fitted to the dataset,
# batch 512, 10 expert epochs, lr 3e-3) reached only 4902 (90.7%) in 90 s.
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
