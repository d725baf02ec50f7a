# CSV plus a Rerun recording (recording.rrd) of the learning curves: `rerun RUN_DIR/recording.rrd`.
# logger.spawn=true also opens a live viewer; logger.replay_every=FRAMES draws greedy replays into it (docs/replays.md).
name: rerun
rerun: true
