# TD3: twin critics, target policy smoothing, delayed actor updates, Gaussian exploration
# (unified/algorithms/td3.py; every field documented there and in off_policy.py's ActorCriticConfig).
defaults:
  - /schema/algo/td3@_here_
  - _self_
