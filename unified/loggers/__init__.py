"""Loggers: CSV always, Rerun on request (logger=rerun)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from unified.loggers.base import Logger, Loggers
from unified.loggers.csv import CSVLogger

__all__ = ["Logger", "Loggers", "CSVLogger", "open_loggers"]


def open_loggers(logger_cfg, run_dir: Path, positions: Optional[list[dict]] = None) -> Loggers:
    """The loggers `logger_cfg` asks for, writing into run_dir; with `positions` (a resume; [] for a
    restart), each file is first cut back to where the checkpoint left it."""
    loggers: list[Logger] = [CSVLogger(run_dir)]
    if logger_cfg.rerun:
        from unified.loggers.rerun import RerunLogger  # rerun-sdk only when asked for

        loggers.append(RerunLogger(run_dir, run_dir.name, spawn=logger_cfg.spawn))
    group = Loggers(loggers)
    if positions is not None:
        group.rewind_to(positions)
    return group
