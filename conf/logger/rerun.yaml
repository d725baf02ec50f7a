# CSV plus a Rerun recording (recording.rrd) of the learning curves: `rerun RUN_DIR/recording.rrd`.
defaults:
  - /schema/logger/logger@_here_
  - _self_
name: rerun
rerun: true
spawn: false   # true also opens a live viewer
