# Sized from the env's specs at build time (unified/networks/mlp.py).
defaults:
  - /schema/network/mlp@_here_
  - _self_
