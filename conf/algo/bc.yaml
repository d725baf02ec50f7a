# Behaviour cloning (unified/algorithms/bc.py): supervised learning of a dataset's actions (TorchRL BCLoss).
# Needs algo.dataset=PATH: a dataset written by `unified-run mode=record checkpoint.load=RUN_DIR`.
defaults:
  - /schema/algo/bc@_here_
  - _self_
