# metrics.csv, eval.csv and updates.csv in the run folder.
defaults:
  - /schema/logger/logger@_here_
  - _self_
name: csv
