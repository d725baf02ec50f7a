# GAIL (unified/algorithms/gail.py): a GAILLoss discriminator's reward -log(1 - D(s, a)) trained into
# PPO, with a behaviour-cloning warm start (algo.bc_warmstart=false: the thesis's "GAIL w/o BC").
# Needs algo.dataset=PATH: a dataset written by `unified-run mode=record checkpoint.load=RUN_DIR`.
defaults:
  - /schema/algo/gail@_here_
  - _self_
