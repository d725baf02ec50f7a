"""What a logger is handed by the loop: closed reward windows and per-batch scalars.

Loggers only read; `position()` says how far they wrote, so a resumed run can cut anything
written after its last checkpoint and continue from there.
"""

from __future__ import annotations

from unified.metrics import Window


class Logger:
    def log_window(self, stream: str, window: Window) -> None:
        """stream: "train" (the training reward stream) or "eval" (an evaluation rollout)."""

    def log_scalars(self, frames: int, seconds: float, scalars: dict[str, float]) -> None:
        """Losses, frames/s, episode returns... once per collected batch."""

    def log_replay(self, frames: int, seconds: float, episode) -> None:
        """logger.replay_every: one greedy episode (unified/replay.py's Episode) to draw; most loggers skip it."""

    def position(self) -> dict:
        return {}

    def rewind(self, position: dict) -> None:
        """Drops what was written after `position` (resume)."""

    def close(self) -> None:
        pass
