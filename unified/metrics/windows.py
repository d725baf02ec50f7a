"""The thesis's metrics (section 4.1), made precise for N envs stepped together.

Definitions (docs/metrics.md has them with examples):
- Each env stream's rewards are cut into consecutive windows of `window` (1000) of its own
  interactions, as in the thesis for its single env. All N envs step together, so every stream
  closes its k-th window at the same step call, after k * window * N interactions in total.
- The reward of window k is the mean over the N streams of their k-th window sums (for N = 1,
  exactly the thesis's number). A window still open when training stops is partial: it is not a
  window, and it never counts for the maximum.
- Maximum reward: the largest window reward. Steps / time to the maximum: total interactions and
  training seconds at the close of the *first* window that reached it (ties keep the first).
- Mean step duration: training seconds / total interactions (collection and learning included).
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass
from typing import Optional

import numpy as np

TIE_TOLERANCE = 1e-9  # window rewards within this of the best are ties, not new maxima


@dataclass
class Window:
    index: int  # 1-based window number
    frames: int  # total interactions (all envs) when it closed
    seconds: float  # training seconds when it closed
    reward: float  # mean over env streams of the reward summed over the window
    episode_return: Optional[float] = None  # evaluation only: mean return of the episodes that ended in it
    # eval.episodes only (None in the eval.steps window): the episodes run and their statistics (population std)
    episodes: Optional[int] = None
    return_std: Optional[float] = None
    length_mean: Optional[float] = None
    length_std: Optional[float] = None
    success_rate: Optional[float] = None  # None also where the env reports no is_success


class RewardWindows:
    """Turns batches of rewards [num_envs, T] into closed thesis windows."""

    def __init__(self, num_envs: int, window: int = 1000):
        self.num_envs, self.window = num_envs, window
        self.open_sums = np.zeros(num_envs, dtype=np.float64)  # reward so far in the open window
        self.open_steps = 0  # steps of each stream in the open window
        self.closed = 0  # windows closed so far
        self.frames = 0  # interactions seen so far (all envs)

    def add(self, rewards: np.ndarray, seconds: np.ndarray) -> list[Window]:
        """rewards [num_envs, T]; seconds [T]: training clock at each of the T step calls."""
        rewards = np.asarray(rewards, dtype=np.float64).reshape(self.num_envs, -1)
        steps = rewards.shape[1]
        out, t = [], 0
        while t < steps:
            take = min(self.window - self.open_steps, steps - t)
            self.open_sums += rewards[:, t : t + take].sum(axis=1)
            self.open_steps += take
            t += take
            self.frames += take * self.num_envs
            if self.open_steps == self.window:
                self.closed += 1
                out.append(Window(self.closed, self.frames, float(seconds[t - 1]), float(self.open_sums.mean())))
                self.open_sums[:] = 0.0
                self.open_steps = 0
        return out

    def state_dict(self) -> dict:
        return {
            "open_sums": self.open_sums.tolist(),
            "open_steps": self.open_steps,
            "closed": self.closed,
            "frames": self.frames,
        }

    def load_state_dict(self, state: dict) -> None:
        self.open_sums = np.asarray(state["open_sums"], dtype=np.float64)
        self.open_steps, self.closed, self.frames = state["open_steps"], state["closed"], state["frames"]


class BestWindow:
    """Maximum window reward and when it was first reached."""

    def __init__(self):
        self.best: Optional[Window] = None
        self.last_reward: Optional[float] = None

    def update(self, window: Window) -> bool:
        """Returns True when `window` sets a new maximum."""
        self.last_reward = window.reward
        if self.best is None or window.reward > self.best.reward + TIE_TOLERANCE:
            self.best = window
            return True
        return False

    def summary(self) -> dict:
        if self.best is None:
            return {"max_reward": None, "steps_to_max": None, "time_to_max": None}
        return {"max_reward": self.best.reward, "steps_to_max": self.best.frames, "time_to_max": self.best.seconds}

    def state_dict(self) -> dict:
        return {"best": None if self.best is None else asdict(self.best), "last_reward": self.last_reward}

    def load_state_dict(self, state: dict) -> None:
        self.best = None if state["best"] is None else Window(**state["best"])
        self.last_reward = state["last_reward"]


class ReturnTarget:
    """When the training stream and the evaluations first reach an episode-return target.

    Training: the mean return of the last `episodes` finished episodes (in the order they ended,
    all envs together; RL Zoo's and SB3's "solved" test). Evaluation: one rollout's mean episode
    return. Each is recorded once, as (frames, seconds) of the batch or evaluation that reached it.
    """

    def __init__(self, target: Optional[float], episodes: int = 10):
        self.target, self.recent = target, deque(maxlen=episodes)
        self.train: Optional[dict] = None
        self.eval: Optional[dict] = None

    def add_train(self, returns: list[float], frames: int, seconds: float) -> None:
        for value in returns:  # kept without a target too: the progress line and summary show its mean
            self.recent.append(value)
            full = len(self.recent) == self.recent.maxlen
            if (
                self.target is not None
                and self.train is None
                and full
                and sum(self.recent) / len(self.recent) >= self.target
            ):
                self.train = {"frames": frames, "seconds": seconds}

    def add_eval(self, episode_return: Optional[float], frames: int, seconds: float) -> None:
        if (
            self.target is not None
            and self.eval is None
            and episode_return is not None
            and episode_return >= self.target
        ):
            self.eval = {"frames": frames, "seconds": seconds}

    def summary(self) -> dict:
        return {"target": self.target, "train": self.train, "eval": self.eval}

    def state_dict(self) -> dict:
        return {"recent": list(self.recent), "train": self.train, "eval": self.eval}

    def load_state_dict(self, state: dict) -> None:
        self.recent.clear()
        self.recent.extend(state["recent"])
        self.train, self.eval = state["train"], state["eval"]


def mean_step_ms(seconds: float, frames: int) -> Optional[float]:
    """Mean duration of one env interaction, learning included, in milliseconds."""
    return 1000.0 * seconds / frames if frames else None
