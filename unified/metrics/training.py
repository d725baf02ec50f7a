"""One run's training bookkeeping: the thesis's windows and maxima, episode returns, the return
target and the evaluations, fed by the loop batch by batch and saved in every checkpoint."""

from __future__ import annotations

from collections import deque
from dataclasses import asdict
from typing import Optional

import numpy as np
import torch

from unified.metrics.episodes import episode_returns
from unified.metrics.evaluation import EvalEpisodes
from unified.metrics.windows import TIE_TOLERANCE, BestWindow, ReturnTarget, RewardWindows, Window, mean_step_ms


def ended_successes(successes: torch.Tensor, dones: torch.Tensor) -> list[bool]:
    """The is_success flag of each episode end in `dones` [envs, T], step by step, then env by env."""
    flags = successes.reshape(dones.shape).bool().cpu()
    return flags.T[dones.bool().cpu().T].tolist()


class TrainingMetrics:
    def __init__(self, num_envs: int, window: int, target_return: Optional[float], target_episodes: int):
        self.windows = RewardWindows(num_envs, window)
        self.best_train, self.best_eval = BestWindow(), BestWindow()
        self.target = ReturnTarget(target_return, target_episodes)
        self.open_returns = torch.zeros(num_envs, dtype=torch.float64)  # the open episodes' returns so far
        self.episodes, self.evaluations = 0, 0
        self.last_eval: Optional[Window] = None
        self.last_eval_episodes: Optional[EvalEpisodes] = None  # eval.episodes: the last evaluation's episodes
        self.max_eval_return: Optional[float] = None
        # goal envs (info["is_success"]): each ended training episode's success, the last target_episodes of them
        self.recent_successes: deque = deque(maxlen=target_episodes)
        self.max_eval_success: Optional[float] = None
        self.reports_success = False  # the env gave is_success: summary.json then has the success rates

    def add_batch(
        self,
        rewards: torch.Tensor,
        dones: torch.Tensor,
        step_seconds: np.ndarray,
        frames: int,
        seconds: float,
        successes: Optional[torch.Tensor] = None,
    ) -> tuple[list[float], list[Window]]:
        """rewards, dones [num_envs, T] (cpu); step_seconds [T]: the training clock at each step; frames and
        seconds: the totals after this batch; successes [num_envs, T]: the env's is_success (None: it reports
        none). Returns the episodes that ended and the windows that closed."""
        if successes is not None:  # in the order the episodes ended: step by step, then env by env
            self.reports_success = True
            self.recent_successes.extend(ended_successes(successes, dones))
        returns = episode_returns(rewards, dones, self.open_returns)
        self.episodes += len(returns)
        self.target.add_train(returns, frames, seconds)
        closed = self.windows.add(rewards.numpy(), step_seconds)
        for window in closed:
            self.best_train.update(window)
        return returns, closed

    def add_eval(
        self,
        rewards: torch.Tensor,
        dones: torch.Tensor,
        frames: int,
        seconds: float,
        successes: Optional[torch.Tensor] = None,
    ) -> Window:
        """One evaluation rollout's rewards and dones [envs, steps] as an evaluation window; successes [envs,
        steps] (a goal env's is_success): the share of the episodes ended in it that succeeded."""
        returns = episode_returns(rewards, dones)
        ended = [] if successes is None else ended_successes(successes, dones)
        self.reports_success = self.reports_success or successes is not None
        self.evaluations += 1
        window = Window(
            self.evaluations,
            frames,
            seconds,
            float(rewards.sum(-1).mean()),
            episode_return=float(np.mean(returns)) if returns else None,
            success_rate=float(np.mean(ended)) if ended else None,
        )
        return self._add_eval_window(window, frames, seconds)

    def add_eval_episodes(self, episodes: EvalEpisodes, frames: int, seconds: float) -> Window:
        """One eval.episodes evaluation as an evaluation window: its reward is the mean episode return (there is no
        fixed-length window to sum over), so eval max_reward and the eval target compare whole episodes."""
        self.reports_success = self.reports_success or episodes.successes is not None
        self.evaluations += 1
        window = Window(
            self.evaluations,
            frames,
            seconds,
            episodes.return_mean,
            episode_return=episodes.return_mean,
            episodes=episodes.count,
            return_std=episodes.return_std,
            length_mean=episodes.length_mean,
            length_std=episodes.length_std,
            success_rate=episodes.success_rate,
        )
        self.last_eval_episodes = episodes
        return self._add_eval_window(window, frames, seconds)

    def _add_eval_window(self, window: Window, frames: int, seconds: float) -> Window:
        self.last_eval = window
        self.best_eval.update(window)
        if window.episode_return is not None:
            self.max_eval_return = max(window.episode_return, self.max_eval_return or -float("inf"))
        if window.success_rate is not None:
            self.max_eval_success = max(window.success_rate, self.max_eval_success or 0.0)
        self.target.add_eval(window.episode_return, frames, seconds)
        return window

    @property
    def recent_return(self) -> Optional[float]:
        """The mean return of the last metrics.target_episodes episodes that ended (fewer early on); None before any."""
        recent = self.target.recent
        return sum(recent) / len(recent) if recent else None

    @property
    def recent_success_rate(self) -> Optional[float]:
        """The share of the last metrics.target_episodes training episodes that succeeded (a goal env's is_success
        at their last step); None where the env reports none, or before any episode ended."""
        recent = self.recent_successes
        return sum(recent) / len(recent) if recent else None

    def target_reached(self, stop_at: str, window_target: Optional[float]) -> bool:
        """train.stop_at_target (none | train | eval | both) or train.stop_at_window reached."""
        train, eval_ = self.target.train is not None, self.target.eval is not None
        reached = (
            (stop_at == "train" and train) or (stop_at == "eval" and eval_) or (stop_at == "both" and train and eval_)
        )
        if window_target is not None and self.best_train.best is not None:
            reached = reached or self.best_train.best.reward >= window_target - TIE_TOLERANCE
        return reached

    def summary(self, frames: int, seconds: float, demonstrations=None) -> dict:
        last = self.last_eval
        return {
            "frames": frames,
            "seconds": seconds,
            "episodes": self.episodes,
            "recent_episode_return": self.recent_return,
            "windows": self.windows.closed,
            **self.best_train.summary(),
            "mean_step_ms": mean_step_ms(seconds, frames),
            "eval": {
                **self.best_eval.summary(),
                "last_reward": None if last is None else last.reward,
                "last_episode_return": None if last is None else last.episode_return,
                "max_episode_return": self.max_eval_return,
                "evaluations": self.evaluations,
                **self._success_summary(last),
            },
            **({"recent_success_rate": self.recent_success_rate} if self.reports_success else {}),
            "target_return": self.target.summary(),
            **({} if self.last_eval_episodes is None else {"evaluation": self.last_eval_episodes.summary()}),
            **self._versus_demonstrations(demonstrations),
        }

    def _success_summary(self, last: Optional[Window]) -> dict:
        """summary.json's eval success rates, where the env reports is_success (goal envs)."""
        if not (self.reports_success or (last is not None and last.success_rate is not None)):
            return {}
        return {
            "last_success_rate": None if last is None else last.success_rate,
            "max_success_rate": self.max_eval_success,
        }

    def _versus_demonstrations(self, demos) -> dict:
        """IL runs: the dataset's rewards beside the run's, and the run's as shares of them (thesis 4.1)."""
        if demos is None or not demos.stats:
            return {}
        episode, window = demos.stats["episodes"]["average_reward"], demos.stats["windows"]["average_reward"]

        def share(value, of):
            return None if value is None or not of else value / of

        last_return = None if self.last_eval is None else self.last_eval.episode_return
        return {
            "demonstrations": {
                "dataset": str(demos.path),
                "average_episode_reward": episode,
                "average_window_reward": window,
                "max_reward_share": share(self.best_train.summary().get("max_reward"), window),
                "max_eval_episode_return_share": share(self.max_eval_return, episode),
                "last_eval_episode_return_share": share(last_return, episode),
            }
        }

    def state_dict(self) -> dict:
        return {
            "train_windows": self.windows.state_dict(),
            "best_train": self.best_train.state_dict(),
            "best_eval": self.best_eval.state_dict(),
            "episode_returns": self.open_returns.clone(),
            "max_eval_return": self.max_eval_return,
            "target": self.target.state_dict(),
            "episodes": self.episodes,
            "evaluations": self.evaluations,
            "last_eval": None if self.last_eval is None else asdict(self.last_eval),
            "recent_successes": list(self.recent_successes),
            "max_eval_success": self.max_eval_success,
            "reports_success": self.reports_success,
            **({} if self.last_eval_episodes is None else {"last_eval_episodes": self.last_eval_episodes.state_dict()}),
        }

    def load_state_dict(self, state: dict) -> None:
        self.windows.load_state_dict(state["train_windows"])
        self.best_train.load_state_dict(state["best_train"])
        self.best_eval.load_state_dict(state["best_eval"])
        self.open_returns = state["episode_returns"].clone()
        self.max_eval_return = state["max_eval_return"]
        self.target.load_state_dict(state["target"])
        self.episodes, self.evaluations = state["episodes"], state["evaluations"]
        self.recent_successes.clear()  # absent in a checkpoint from before success rates: none seen
        self.recent_successes.extend(bool(v) for v in state.get("recent_successes", []))
        self.max_eval_success = state.get("max_eval_success")
        self.reports_success = bool(state.get("reports_success", False))
        self.last_eval = None if state["last_eval"] is None else Window(**state["last_eval"])
        episodes = state.get("last_eval_episodes")  # absent: the eval.steps window, or a checkpoint from before it
        self.last_eval_episodes = None if episodes is None else EvalEpisodes.from_state_dict(episodes)
