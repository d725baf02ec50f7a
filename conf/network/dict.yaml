# One encoder per observation key (CNN for images, flatten for vectors), joined, then fully connected layers
# (unified/networks/dict_obs.py); what network=auto picks for dict observations (env=robotics, env=bitflip).
defaults:
  - /schema/network/dict@_here_
  - _self_
