# REINFORCE with Monte Carlo returns and an optional learned baseline (unified/algorithms/reinforce.py;
# every field documented there). network=lstm is the thesis's REINFORCE+LSTM; algo.baseline=false its plain form.
defaults:
  - /schema/algo/reinforce@_here_
  - _self_
