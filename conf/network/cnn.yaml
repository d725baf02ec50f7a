# Sized from the env's specs at build time (unified/networks/cnn.py).
defaults:
  - /schema/network/cnn@_here_
  - _self_
