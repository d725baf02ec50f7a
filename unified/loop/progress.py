"""Progress: a tqdm bar on a terminal, log lines otherwise: frames, frames/s, the last window's reward,
the mean return of the episodes that ended lately, and an ETA from whichever budget binds first."""

from __future__ import annotations

import math
import sys
import time
from typing import Optional


def eta_seconds(frames: int, seconds: float, episodes: int, budget: dict) -> float:
    """Training seconds left until the first of the budgets (frames, seconds, episodes; None: no such
    budget) is reached at the rates so far; nan before any rate is known."""
    if seconds <= 0:
        return math.nan
    left = (
        [max(0.0, budget["frames"] - frames) * seconds / frames]
        if frames > 0 and budget.get("frames") is not None
        else []
    )
    if budget.get("seconds") is not None:
        left.append(max(0.0, budget["seconds"] - seconds))
    if budget.get("episodes") is not None and episodes > 0:
        left.append(max(0.0, budget["episodes"] - episodes) * seconds / episodes)
    return min(left) if left else math.nan


class Progress:
    LOG_EVERY_S = 10.0  # plain log lines at most this often (and at every 10% of the frame budget)

    def __init__(self, mode: str, total_frames: int, label: str, stream=None, budget: Optional[dict] = None):
        """budget: {"frames", "seconds", "episodes"} (None for one not set), for the ETA; by default the frames
        alone."""
        self.stream = stream or sys.stderr
        if mode == "auto":
            mode = "bar" if self.stream.isatty() else "log"
        self.mode, self.total, self.label = mode, total_frames, label
        self.budget = budget or {"frames": total_frames}
        self.bar = None
        self._last_log, self._next_tenth = 0.0, 0.1
        if mode == "bar":
            from tqdm import tqdm

            self.bar = tqdm(
                total=total_frames,
                unit="frame",
                unit_scale=True,
                dynamic_ncols=True,
                file=self.stream,
                desc=label,
                # without tqdm's own elapsed, rate and remaining time: they restart at a resume, ours (postfix) do not
                bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} [{postfix}]",
            )

    def update(
        self,
        frames: int,
        seconds: float,
        last_reward: Optional[float],
        recent_return: Optional[float] = None,
        episodes: int = 0,
        recent_success: Optional[float] = None,
    ) -> None:
        """recent_success: the recent training episodes' success rate (goal envs), shown where there is one."""
        fps = frames / seconds if seconds > 0 else 0.0
        reward = "-" if last_reward is None else f"{last_reward:.1f}"
        returns = "-" if recent_return is None else f"{recent_return:.1f}"
        eta = eta_seconds(frames, seconds, episodes, self.budget)
        eta_text = "-" if math.isnan(eta) else f"{eta:.0f}s"
        if self.bar is not None:
            self.bar.n = min(frames, self.total)
            success = "" if recent_success is None else f" success={recent_success:.2f}"
            self.bar.set_postfix_str(
                f"fps={fps:,.0f} window={reward} return={returns}{success} eta={eta_text}", refresh=False
            )
            self.bar.refresh()
        elif self.mode == "log":
            now = time.monotonic()
            if now - self._last_log >= self.LOG_EVERY_S or frames >= self._next_tenth * self.total:
                self._last_log = now
                while self._next_tenth * self.total <= frames:
                    self._next_tenth += 0.1
                print(
                    f"[{self.label}] frames {frames:,}/{self.total:,}  {fps:,.0f} frames/s  "
                    f"last window reward {reward}  recent episode return {returns}  "
                    f"{'' if recent_success is None else f'recent success rate {recent_success:.2f}  '}ETA {eta_text}",
                    file=self.stream,
                    flush=True,
                )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
