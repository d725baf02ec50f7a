"""What a logger is handed by the loop: closed reward windows, per-batch scalars, replays, videos.

Loggers only read; `position()` says how far they wrote, so a resumed run can cut anything
written after its last checkpoint and continue from there.

Each logger is one file in unified/loggers/, registered in LOGGERS by name with its config (the
sub-config of `logger` that holds its switch, None for those without one). A logger's module
imports its engine (tensorboard, wandb, mlflow, rerun) only when the logger opens.
"""

from __future__ import annotations

import abc
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from unified.common.errors import UserError
from unified.common.registry import Registry
from unified.config.settings import missing_logger_engine
from unified.metrics import Window

LOGGERS: Registry[type["Logger"]] = Registry("logger")

# Metric names every engine gets (CleanRL / TorchRL style prefixes), x-axis = frames
REWARD = {"train": "train/reward", "eval": "eval/reward"}  # a closed reward window (docs/metrics.md)
EPISODE_RETURN = {"train": "train/window_episode_return", "eval": "eval/episode_return"}


def scalar_name(key: str) -> str:
    """A per-batch scalar's name: `train/fps`, `train/loss_objective`, `train/episode_return`, ..."""
    return f"train/{key}"


SUMMARY_PREFIX = "summary/"  # the summary's numbers at the run's end: summary/max_reward, summary/eval.max_reward, ...


def tracker_values(params: dict[str, Any]) -> dict[str, Any]:
    """A flat config (unified.config.run_folder.flat_config) as trackers take it: numbers, strings and booleans as
    they are; lists and None as JSON text (no tracker compares lists)."""
    return {k: v if isinstance(v, (bool, int, float, str)) else json.dumps(v) for k, v in params.items()}


def summary_metrics(summary: dict, prefix: str = SUMMARY_PREFIX) -> dict[str, float]:
    """summary.json's finite numbers (max reward, time to max, eval returns, success rates...) as flat names."""
    metrics = {}
    for key, value in summary.items():
        if isinstance(value, dict):
            metrics.update(summary_metrics(value, f"{prefix}{key}."))
        elif isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
            metrics[f"{prefix}{key}"] = float(value)
    return metrics


@dataclass
class Video:
    """logger.video_every: one greedy episode as RGB frames, [T, H, W, 3] uint8, and the mp4 written of it."""

    frames: np.ndarray
    fps: float
    path: Path  # RUN/videos/<frames>.mp4 (written by the video logger, which runs before the others)


class Logger:
    @staticmethod
    def wanted(logger_cfg) -> bool:
        """Whether `logger_cfg` turns this logger on."""
        return False

    @classmethod
    def open(cls, logger_cfg, run_dir: Path) -> "Logger":
        return cls(run_dir)

    def log_window(self, stream: str, window: Window) -> None:
        """stream: "train" (the training reward stream) or "eval" (an evaluation rollout)."""

    def log_scalars(self, frames: int, seconds: float, scalars: dict[str, float]) -> None:
        """Losses, frames/s, episode returns... once per collected batch."""

    def log_replay(self, frames: int, seconds: float, episode) -> None:
        """logger.replay_every: one greedy episode (unified.episodes.replayer's Episode) to draw;
        most loggers skip it."""

    def log_video(self, frames: int, seconds: float, video: Video) -> None:
        """logger.video_every: one greedy episode as a video; loggers that show none skip it."""

    def log_hparams(self, params: dict[str, Any]) -> None:
        """The run's resolved config as `tracker_values` (at the start of every part of a run: a resume repeats it)."""

    def log_summary(self, frames: int, summary: dict) -> None:
        """summary.json's contents once the run ends (`summary_metrics` gives its numbers)."""

    def position(self) -> dict:
        return {}

    def rewind(self, position: dict) -> None:
        """Drops what was written after `position` (resume); an empty one: everything (a restart)."""

    def close(self) -> None:
        pass


def check_engines(logger_cfg) -> None:
    """UserError (one line) for the first logger asked for whose engine is not installed (unified.config.validation
    checks the same before a run starts: the engines each needs are declared in unified.config.settings)."""
    problem = missing_logger_engine(logger_cfg)
    if problem:
        raise UserError(problem)


# Checkpoints written before loggers were named kept their positions as a list: CSV's, then Rerun's.
_UNNAMED_ORDER = ("csv", "rerun")


class MetricsAtStep(Logger, abc.ABC):
    """A logger whose engine takes a dict of named metrics at a step (frames): W&B and MLflow."""

    @abc.abstractmethod
    def _log(self, metrics: dict[str, float], step: int) -> None:
        """Writes `metrics` at `step` (frames)."""

    def log_window(self, stream: str, window: Window) -> None:
        metrics = {REWARD[stream]: window.reward}
        if window.episode_return is not None:
            metrics[EPISODE_RETURN[stream]] = window.episode_return
        self._log(metrics, window.frames)

    def log_scalars(self, frames: int, seconds: float, scalars: dict[str, float]) -> None:
        self._log({scalar_name(key): float(value) for key, value in scalars.items()}, frames)

    def log_summary(self, frames: int, summary: dict) -> None:
        self._log(summary_metrics(summary), frames)  # at the last step: each engine's summary shows the last values


class Loggers(Logger):
    """The run's loggers as one: each call goes to all of them, in order (CSV first, then the video files)."""

    def __init__(self, loggers: dict[str, Logger] | list[Logger]):
        self.named = dict(loggers) if isinstance(loggers, dict) else {str(i): lg for i, lg in enumerate(loggers)}
        self.loggers = list(self.named.values())

    def log_window(self, stream: str, window: Window) -> None:
        for logger in self.loggers:
            logger.log_window(stream, window)

    def log_scalars(self, frames: int, seconds: float, scalars: dict[str, float]) -> None:
        for logger in self.loggers:
            logger.log_scalars(frames, seconds, scalars)

    def log_replay(self, frames: int, seconds: float, episode) -> None:
        for logger in self.loggers:
            logger.log_replay(frames, seconds, episode)

    def log_video(self, frames: int, seconds: float, video: Video) -> None:
        for logger in self.loggers:
            logger.log_video(frames, seconds, video)

    def log_hparams(self, params: dict[str, Any]) -> None:
        for logger in self.loggers:
            logger.log_hparams(params)

    def log_summary(self, frames: int, summary: dict) -> None:
        for logger in self.loggers:
            logger.log_summary(frames, summary)

    def positions(self) -> dict[str, dict]:
        return {name: logger.position() for name, logger in self.named.items()}

    def rewind_to(self, positions: dict[str, dict] | list[dict]) -> None:
        """Each logger to its position; one without (a logger added since, a restarted run: {} or []) to the start."""
        if isinstance(positions, (list, tuple)):
            positions = dict(zip(_UNNAMED_ORDER, positions))
        for name, logger in self.named.items():
            logger.rewind(positions.get(name, {}))

    def close(self) -> None:
        for logger in self.loggers:
            logger.close()
