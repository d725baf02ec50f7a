"""Loggers, one file each, registered in LOGGERS by name: csv (always), rerun, tensorboard, wandb,
mlflow, and video (logger.video_every). `logger=NAME` turns one on, `logger=[csv,rerun,tensorboard]`
several (docs/loggers.md). Importing this package imports each module in it, none of which imports
its engine before the logger opens."""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path
from typing import Optional

from unified.loggers.base import LOGGERS, Logger, Loggers, Video, check_engines, summary_metrics, tracker_values
from unified.loggers.csv import CSVLogger
from unified.loggers.video import video_schedule

for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")

__all__ = [
    "LOGGERS",
    "Logger",
    "Loggers",
    "Video",
    "CSVLogger",
    "check_engines",
    "summary_metrics",
    "tracker_values",
    "open_loggers",
    "video_schedule",
    "wanted",
]

FIRST = ("csv", "video")  # the run's own files first: the engines after them read the video's mp4


def wanted(logger_cfg) -> list[str]:
    """The names of the loggers `logger_cfg` turns on, in the order they are called."""
    names = [entry.name for entry in LOGGERS.entries() if entry.target.wanted(logger_cfg)]
    return sorted(names, key=lambda name: (name not in FIRST, FIRST.index(name) if name in FIRST else 0, name))


def open_loggers(logger_cfg, run_dir: Path, positions: Optional[dict | list] = None) -> Loggers:
    """The loggers `logger_cfg` asks for, writing into run_dir; with `positions` (a resume; {} or [] for a
    restart), each is first cut back to where the checkpoint left it."""
    check_engines(logger_cfg)
    group = Loggers({name: LOGGERS[name].target.open(logger_cfg, Path(run_dir)) for name in wanted(logger_cfg)})
    if positions is not None:
        group.rewind_to(positions)
    return group
