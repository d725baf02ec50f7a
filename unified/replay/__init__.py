"""Replays: what a trained agent does, as a Rerun recording (docs/replays.md).

    unified-replay RUN_DIR_OR_CHECKPOINT [episodes=N] [out=FILE.rrd] [seed=INT] [max_steps=INT]

rebuilds the run's env and algorithm from its config.yaml, loads the policy of its newest
checkpoint (or of the checkpoint folder given) with `torch.load(weights_only=True)`, plays N
greedy episodes (ExplorationType.DETERMINISTIC, eval mode) on one env copy and writes
<run>/replay.rrd (replay_1.rrd, ... when that exists: nothing is overwritten). `rerun FILE.rrd`
opens it laid out to watch. During training, `logger=rerun logger.replay_every=N` draws one such
episode into the run's recording.rrd every N frames with the same code (unified.episodes).

A consumer on top: nothing in the loop, the algorithms or the loggers imports this package. The episodes
themselves (`Replayer`, scenes, drawing) are unified.episodes'; a run folder's checkpoint and config.yaml
are unified.config.run_folder's. `cli` is `unified-replay` (`replay`, `main`).
"""
