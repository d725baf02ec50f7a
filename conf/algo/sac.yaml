# SAC: TanhNormal actor, twin Q critics, soft target updates, learned entropy temperature
# (unified/algorithms/sac.py; every field documented there and in off_policy.py's ActorCriticConfig).
defaults:
  - /schema/algo/sac@_here_
  - _self_
