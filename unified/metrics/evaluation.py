"""The episode evaluation protocol's bookkeeping (eval.episodes): which env runs how many episodes, and
the statistics of the episodes it ran. The rollout itself is unified.loop.experiment's `run_episodes`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np


def episode_targets(episodes: int, envs: int) -> list[int]:
    """Episodes each of `envs` env copies runs, fixed before the rollout (SB3's evaluate_policy): env i runs
    (episodes + i) // envs, so a copy whose episodes are short cannot take the place of a slow one's."""
    return [(episodes + i) // envs for i in range(envs)]


@dataclass
class EvalEpisodes:
    """One evaluation's finished episodes, env copy by env copy (env 0's first, then env 1's, ...)."""

    returns: list[float]
    lengths: list[int]
    envs: list[int]  # the env copy that ran each episode
    successes: Optional[list[bool]] = None  # None: the env reports no is_success
    deterministic: bool = True
    steps: int = 0  # step calls the rollout took (all copies together count once per call)

    @property
    def count(self) -> int:
        return len(self.returns)

    @property
    def return_mean(self) -> float:
        return float(np.mean(self.returns))

    @property
    def return_std(self) -> float:
        return float(np.std(self.returns))  # population std (ddof=0), as SB3's evaluate_policy

    @property
    def length_mean(self) -> float:
        return float(np.mean(self.lengths))

    @property
    def length_std(self) -> float:
        return float(np.std(self.lengths))

    @property
    def success_rate(self) -> Optional[float]:
        return None if self.successes is None else float(np.mean(self.successes))

    def line(self) -> str:
        """What mode=eval prints: `return 241.3 +- 12.0 over 10 episodes (length 241 +- 12)`."""
        text = (
            f"return {self.return_mean:.1f} +- {self.return_std:.1f} over {self.count} episodes "
            f"(length {self.length_mean:.0f} +- {self.length_std:.0f})"
        )
        return text if self.success_rate is None else f"{text}, success rate {self.success_rate:.2f}"

    def summary(self) -> dict:
        """summary.json's "evaluation" block."""
        return {
            "protocol": "episodes",
            "episodes": self.count,
            "deterministic": self.deterministic,
            "return_mean": self.return_mean,
            "return_std": self.return_std,
            "length_mean": self.length_mean,
            "length_std": self.length_std,
            "success_rate": self.success_rate,
            "returns": list(self.returns),
            "lengths": list(self.lengths),
            "envs": list(self.envs),
            "successes": None if self.successes is None else list(self.successes),
        }

    def state_dict(self) -> dict:
        return {
            "returns": list(self.returns),
            "lengths": list(self.lengths),
            "envs": list(self.envs),
            "successes": self.successes,
            "deterministic": self.deterministic,
            "steps": self.steps,
        }

    @classmethod
    def from_state_dict(cls, state: dict) -> "EvalEpisodes":
        return cls(
            [float(v) for v in state["returns"]],
            [int(v) for v in state["lengths"]],
            [int(v) for v in state["envs"]],
            None if state["successes"] is None else [bool(v) for v in state["successes"]],
            bool(state["deterministic"]),
            int(state["steps"]),
        )
