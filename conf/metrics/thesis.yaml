# Thesis 4.1: reward summed over windows of 1000 interactions of each env stream (docs/metrics.md).
defaults:
  - /schema/metrics/thesis@_here_
  - _self_
window: 1000
