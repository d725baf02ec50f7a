# DAgger (unified/algorithms/dagger.py): thesis Algorithm 6 with algo.dataset=PATH (an expert network
# trained on the dataset labels the learner's states), or standard DAgger with algo.expert=RUN_DIR.
defaults:
  - /schema/algo/dagger@_here_
  - _self_
