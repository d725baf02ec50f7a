"""Work due every N frames (evaluations, replays, checkpoints), checked between batches."""

from __future__ import annotations

from typing import Optional


class Every:
    """Due once the frame count reaches `next`; `advance` moves `next` past the frames done, so a
    batch that crosses several periods triggers once. A period of 0 (or None) is never due."""

    def __init__(self, period: Optional[int], frames: int = 0):
        self.period = period or 0
        self.next: Optional[int] = (frames // self.period + 1) * self.period if self.period else None

    def due(self, frames: int) -> bool:
        return self.next is not None and frames >= self.next

    def advance(self, frames: int) -> None:
        if self.next is not None:
            while self.next <= frames:
                self.next += self.period
