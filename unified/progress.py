"""Progress: a tqdm bar on a terminal (frames, frames/s, last reward, ETA), log lines otherwise."""

from __future__ import annotations

import sys
import time
from typing import Optional


class Progress:
    LOG_EVERY_S = 10.0  # plain log lines at most this often (and at every 10% of the budget)

    def __init__(self, mode: str, total_frames: int, label: str, stream=None):
        self.stream = stream or sys.stderr
        if mode == "auto":
            mode = "bar" if self.stream.isatty() else "log"
        self.mode, self.total, self.label = mode, total_frames, label
        self.bar = None
        self._last_log, self._next_tenth = 0.0, 0.1
        if mode == "bar":
            from tqdm import tqdm

            self.bar = tqdm(total=total_frames, unit="frame", unit_scale=True, dynamic_ncols=True, file=self.stream, desc=label)

    def update(self, frames: int, seconds: float, last_reward: Optional[float]) -> None:
        fps = frames / seconds if seconds > 0 else 0.0
        reward = "-" if last_reward is None else f"{last_reward:.1f}"
        if self.bar is not None:
            self.bar.n = min(frames, self.total)
            self.bar.set_postfix_str(f"fps={fps:,.0f} reward={reward}", refresh=False)
            self.bar.refresh()
        elif self.mode == "log":
            now = time.monotonic()
            if now - self._last_log >= self.LOG_EVERY_S or frames >= self._next_tenth * self.total:
                self._last_log = now
                while self._next_tenth * self.total <= frames:
                    self._next_tenth += 0.1
                eta = max(0, self.total - frames) / fps if fps > 0 else float("nan")
                print(f"[{self.label}] frames {frames:,}/{self.total:,}  {fps:,.0f} frames/s  last window reward {reward}  ETA {eta:.0f}s",
                      file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
