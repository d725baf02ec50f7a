# Sized from the env's specs at build time (unified/networks/lstm.py).
defaults:
  - /schema/network/lstm@_here_
  - _self_
