"""Learning curves as a Rerun recording (`logger=rerun`), saved as recording.rrd in the run dir.

Every point is on two timelines: `frames` (env interactions) and `train_time` (training
wall-clock), so the thesis's reward-per-time plots and reward-per-step plots are one click apart.
A resumed run writes recording_<n>.rrd next to the first part (an .rrd cannot be appended to),
with the same recording id, so the viewer merges the parts: `rerun RUN_DIR/*.rrd`.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
from typing import TYPE_CHECKING

from unified.config.settings import LoggerConfig
from unified.loggers.base import LOGGERS, Logger
from unified.metrics import Window

if TYPE_CHECKING:
    import rerun.blueprint as rrb


@contextlib.contextmanager
def analytics_off(allowed: bool):
    """Rerun's viewer sends usage analytics unless it runs on CI (its own switch: the CI variable,
    rerun-sdk 0.41 has no other one short of the user's `rerun analytics disable`); so the viewer
    we spawn gets CI=1, unless the user allows them (logger.rerun_analytics=true)."""
    if allowed or "CI" in os.environ:
        yield
        return
    os.environ["CI"] = "1"
    try:
        yield
    finally:
        os.environ.pop("CI", None)


def curves_views() -> "rrb.Container":
    import rerun.blueprint as rrb

    return rrb.Vertical(
        rrb.TimeSeriesView(origin="/reward", name="Reward per 1000-step window"),
        rrb.TimeSeriesView(origin="/train", name="Losses and speed"),
        name="Learning curves",
    )


def curves_blueprint() -> "rrb.Blueprint":
    import rerun.blueprint as rrb

    return rrb.Blueprint(curves_views(), rrb.TimePanel(timeline="train_time"), collapse_panels=True)


def curves_and_replay_blueprint(layout) -> "rrb.Blueprint":
    """logger.replay_every: the curves beside the latest replay (unified.replay); the time panel
    stays open to scrub (train_time / frames: the curves; step: play a replay)."""
    import rerun.blueprint as rrb

    from unified.episodes.drawing import replay_views

    return rrb.Blueprint(
        rrb.Horizontal(curves_views(), replay_views(layout), column_shares=[2, 3]),
        rrb.TimePanel(timeline="train_time"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


@LOGGERS.register("rerun", None)
class RerunLogger(Logger):
    @staticmethod
    def wanted(logger_cfg: LoggerConfig) -> bool:
        return bool(logger_cfg.rerun)  # a plain switch (logger.rerun), as before loggers had sub-configs

    @classmethod
    def open(cls, logger_cfg: LoggerConfig, run_dir: Path) -> "RerunLogger":
        return cls(run_dir, Path(run_dir).name, spawn=logger_cfg.spawn, analytics=logger_cfg.rerun_analytics)

    def __init__(self, run_dir: Path, run_name: str, spawn: bool = False, analytics: bool = False):
        import rerun as rr

        self.rr = rr
        run_dir = Path(run_dir)
        self.path, part = run_dir / "recording.rrd", 0
        while self.path.exists():  # never overwrite an earlier part (a resumed run)
            part += 1
            self.path = run_dir / f"recording_{part}.rrd"
        # One RecordingStream per run: Hydra runs the jobs of a sweep in one process.
        self.rec = rr.RecordingStream("unified", recording_id=run_name)
        if spawn:  # opt-in live viewer (a local process) beside the file; never in tests or CI
            with analytics_off(analytics):
                self.rec.spawn(connect=False)
            self.rec.set_sinks(rr.FileSink(self.path), rr.GrpcSink(), default_blueprint=curves_blueprint())
        else:
            self.rec.save(self.path, default_blueprint=curves_blueprint())
        self.replays, self.replay_step = 0, 0  # logger.replay_every: replays drawn, next free `step`
        self._replay_layout_sent = False  # each part of a recording gets the replay's geometry and views once

    def _at(self, frames: int, seconds: float) -> None:
        self.rec.set_time("frames", sequence=int(frames))
        self.rec.set_time("train_time", duration=float(seconds))

    def log_window(self, stream: str, window: Window) -> None:
        self._at(window.frames, window.seconds)
        self.rec.log(f"reward/{stream}", self.rr.Scalars(window.reward))
        if window.episode_return is not None:
            self.rec.log(f"episode_return/{stream}", self.rr.Scalars(window.episode_return))

    def log_scalars(self, frames: int, seconds: float, scalars: dict[str, float]) -> None:
        self._at(frames, seconds)
        for key, value in scalars.items():
            self.rec.log(f"train/{key}", self.rr.Scalars(float(value)))

    def log_replay(self, frames: int, seconds: float, episode) -> None:
        """One replay episode (unified.episodes.replayer) at this point of the curves (`frames`,
        `train_time`), on the `step` timeline after the previous replays, `episode` = its number."""
        import dataclasses

        from unified.episodes import drawing

        if not self._replay_layout_sent:
            drawing.log_static(self.rec, episode.layout)
            self.rec.send_blueprint(curves_and_replay_blueprint(episode.layout), make_active=True, make_default=True)
            self._replay_layout_sent = True
        episode = dataclasses.replace(episode, index=self.replays)
        self.replay_step = drawing.draw_episode(
            self.rec, episode, self.replay_step, {"frames": frames, "train_time": seconds}
        )
        self.replays += 1

    def position(self) -> dict:
        return {"replays": self.replays, "replay_step": self.replay_step}

    def rewind(self, position: dict) -> None:
        # a resumed run's part continues the `step` timeline where the checkpoint left it
        self.replays, self.replay_step = position.get("replays", 0), position.get("replay_step", 0)

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()
