# The default: network=cnn for image observations [C, H, W], network=mlp for vectors, each with its
# own defaults (unified/networks/auto.py); the run's config.yaml names the network it picked.
defaults:
  - /schema/network/auto@_here_
  - _self_
