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
        """logger.replay_every: one greedy episode (unified.replay.replayer's Episode) to draw; most loggers skip it."""

    def position(self) -> dict:
        return {}

    def rewind(self, position: dict) -> None:
        """Drops what was written after `position` (resume)."""

    def close(self) -> None:
        pass


class Loggers(Logger):
    """The run's loggers as one: each call goes to all of them, in order."""

    def __init__(self, loggers: list[Logger]):
        self.loggers = list(loggers)

    def log_window(self, stream: str, window: Window) -> None:
        for logger in self.loggers:
            logger.log_window(stream, window)

    def log_scalars(self, frames: int, seconds: float, scalars: dict[str, float]) -> None:
        for logger in self.loggers:
            logger.log_scalars(frames, seconds, scalars)

    def log_replay(self, frames: int, seconds: float, episode) -> None:
        for logger in self.loggers:
            logger.log_replay(frames, seconds, episode)

    def positions(self) -> list[dict]:
        return [logger.position() for logger in self.loggers]

    def rewind_to(self, positions: list[dict]) -> None:
        """Each logger to its position; one without (an empty list: a restarted run) to the start."""
        for i, logger in enumerate(self.loggers):
            logger.rewind(positions[i] if i < len(positions) else {})

    def close(self) -> None:
        for logger in self.loggers:
            logger.close()
