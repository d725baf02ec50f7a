"""`unified-replay RUN_DIR_OR_CHECKPOINT [episodes=N] [out=FILE.rrd] [seed=INT] [max_steps=INT]`:
a run's policy played greedily into a new .rrd; user mistakes are one line on stderr and exit status 2."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import rerun as rr

from unified.common.console import console_main
from unified.common.errors import UserError
from unified.config.run_folder import load_run_config, locate
from unified.episodes.drawing import ROOT, draw_episode, log_static, replay_blueprint
from unified.episodes.replayer import DEFAULT_MAX_STEPS, Episode, Replayer

USAGE = "usage: unified-replay RUN_DIR_OR_CHECKPOINT [episodes=N] [out=FILE.rrd] [seed=INT] [max_steps=INT]"
HELP = f"""{USAGE}

Plays a trained policy greedily and writes a Rerun recording: `rerun FILE.rrd` to watch it.
  RUN_DIR_OR_CHECKPOINT  a run folder (its newest checkpoint) or one of its checkpoints/ckpt_* folders
  episodes=N             episodes to play, one after another on the `step` timeline (default 1)
  out=FILE.rrd           where to write (default RUN/replay.rrd, else replay_1.rrd, ...; never overwritten)
  seed=INT               the env's seed (default: the seed of the run's evaluations)
  max_steps=INT          cut an episode still running after this many steps (default {DEFAULT_MAX_STEPS})
Entities, timelines and views: docs/replays.md"""


def output_path(run_dir: Path, out: Optional[str]) -> Path:
    """out=FILE as given (refused if it exists), or <run>/replay.rrd, replay_1.rrd, ... (the first free one)."""
    if out is not None:
        path = Path(out).expanduser()
        if path.suffix != ".rrd":
            raise UserError(f"out={out}: a Rerun recording's name ends in .rrd; pass out=FILE.rrd")
        if path.exists():
            raise UserError(
                f"out={out} already exists and replays never overwrite; pass another out=FILE.rrd or remove it"
            )
        if not path.parent.is_dir():
            raise UserError(f"out={out}: folder {path.parent} does not exist; create it or pass another out=FILE.rrd")
        return path
    path, n = run_dir / "replay.rrd", 0
    while path.exists():
        n += 1
        path = run_dir / f"replay_{n}.rrd"
    return path


def replay(
    source: str | Path,
    episodes: int = 1,
    out: Optional[str] = None,
    seed: Optional[int] = None,
    max_steps: int = DEFAULT_MAX_STEPS,
) -> tuple[Path, list[Episode]]:
    """Replays the policy of a run folder or checkpoint folder into a new .rrd; returns it and the episodes."""
    from unified.loop.experiment import EVAL_SEED_OFFSET, Experiment

    if episodes < 1 or max_steps < 1:
        raise UserError(f"episodes={episodes} and max_steps={max_steps} must be positive; pass values above 0")
    run_dir, checkpoint = locate(source)
    cfg = load_run_config(run_dir)
    cfg.device, cfg.env.num_envs, cfg.env.eval_num_envs = "cpu", 1, 1  # one copy each: only the replay env is used
    path = output_path(run_dir, out)
    experiment = Experiment(cfg, run_dir)  # env, algorithm and the checks unified-run makes
    experiment.load_weights(str(checkpoint), full=False)
    seed = cfg.seed + EVAL_SEED_OFFSET if seed is None else int(seed)  # the evaluation's start states by default
    replayer = Replayer.build(cfg, experiment.algo, experiment.device, seed, experiment.normalization)

    played = [replayer.episode(0, max_steps)]
    rec = rr.RecordingStream("unified-replay", recording_id=f"{run_dir.name}/{checkpoint.name}")
    rec.save(path, default_blueprint=replay_blueprint(played[0].layout))
    try:
        # (temporal, at the first step: a static row would hide every later one of this entity)
        rec.set_time("step", sequence=0)
        rec.set_time("episode", sequence=0)
        rec.log(
            f"{ROOT}/events",
            rr.TextLog(
                f"replay of {checkpoint} ({cfg.env.name}, {cfg.algo.name}, {cfg.network.name}): "
                f"{episodes} greedy episode(s)"
            ),
        )
        rec.reset_time()
        log_static(rec, played[0].layout)
        step = draw_episode(rec, played[0])
        for index in range(1, episodes):
            played.append(replayer.episode(index, max_steps))
            step = draw_episode(rec, played[-1], step)
    finally:
        rec.flush()
        rec.disconnect()
        replayer.env.close()
    return path, played


def parse_args(argv: list[str]) -> tuple[str, dict[str, Any]]:
    types = {"episodes": int, "out": str, "seed": int, "max_steps": int}
    source, options = None, {}
    for arg in argv:
        key, eq, value = arg.partition("=")
        if eq and key in types:
            try:
                options[key] = types[key](value)
            except ValueError:
                raise UserError(f"{key}={value}: expected an integer; e.g. {key}=3") from None
        elif eq and not Path(arg).exists():
            raise UserError(f"unknown option {key}={value}; options: {', '.join(f'{k}=' for k in types)} ({USAGE})")
        elif source is None:
            source = arg
        else:
            raise UserError(f"one run folder or checkpoint at a time (got {source} and {arg}); {USAGE}")
    if source is None:
        raise UserError(f"no run folder given; {USAGE}")
    return source, options


def main(argv: Optional[list[str]] = None) -> None:
    def body(args: list[str]):
        source, options = parse_args(args)
        return replay(source, **options)

    replayed = console_main("unified-replay", HELP, argv, body)
    if replayed is None:
        return
    path, played = replayed
    for ep in played:
        print(f"episode {ep.index}: {len(ep.steps)} steps, return {ep.episode_return:.3f} ({ep.end})")
    print(f"replay: {path}\nopen it with: rerun {path}")


if __name__ == "__main__":
    main()
