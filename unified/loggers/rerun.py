"""Learning curves as a Rerun recording (`logger=rerun`), saved as recording.rrd in the run dir.

Every point is on two timelines: `frames` (env interactions) and `train_time` (training
wall-clock), so the thesis's reward-per-time plots and reward-per-step plots are one click apart.
A resumed run writes recording_<n>.rrd next to the first part (an .rrd cannot be appended to),
with the same recording id, so the viewer merges the parts: `rerun RUN_DIR/*.rrd`.
"""

from __future__ import annotations

from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from unified.loggers.base import Logger
from unified.metrics import Window


def curves_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.TimeSeriesView(origin="/reward", name="Reward per 1000-step window"),
            rrb.TimeSeriesView(origin="/train", name="Losses and speed"),
        ),
        rrb.TimePanel(timeline="train_time"),
        collapse_panels=True,
    )


class RerunLogger(Logger):
    def __init__(self, run_dir: Path, run_name: str, spawn: bool = False):
        run_dir = Path(run_dir)
        self.path, part = run_dir / "recording.rrd", 0
        while self.path.exists():  # never overwrite an earlier part (a resumed run)
            part += 1
            self.path = run_dir / f"recording_{part}.rrd"
        # One RecordingStream per run: Hydra runs the jobs of a sweep in one process (TRAPS.md).
        self.rec = rr.RecordingStream("unified", recording_id=run_name)
        if spawn:  # opt-in live viewer (a local process) beside the file; never in tests or CI
            self.rec.spawn(connect=False)
            self.rec.set_sinks(rr.FileSink(self.path), rr.GrpcSink(), default_blueprint=curves_blueprint())
        else:
            self.rec.save(self.path, default_blueprint=curves_blueprint())

    def _at(self, frames: int, seconds: float) -> None:
        self.rec.set_time("frames", sequence=int(frames))
        self.rec.set_time("train_time", duration=float(seconds))

    def log_window(self, stream: str, window: Window) -> None:
        self._at(window.frames, window.seconds)
        self.rec.log(f"reward/{stream}", rr.Scalars(window.reward))
        if window.episode_return is not None:
            self.rec.log(f"episode_return/{stream}", rr.Scalars(window.episode_return))

    def log_scalars(self, frames: int, seconds: float, scalars: dict[str, float]) -> None:
        self._at(frames, seconds)
        for key, value in scalars.items():
            self.rec.log(f"train/{key}", rr.Scalars(float(value)))

    def close(self) -> None:
        self.rec.flush()
        self.rec.disconnect()
