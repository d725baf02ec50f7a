# CSV plus a Rerun recording (recording.rrd) of the learning curves: `rerun RUN_DIR/recording.rrd`.
defaults:
  - /schema/logger/logger@_here_
  - _self_
name: rerun
rerun: true
spawn: false   # true also opens a live viewer
replay_every: 0   # > 0: a greedy replay episode drawn into the recording every this many frames (docs/replays.md)
