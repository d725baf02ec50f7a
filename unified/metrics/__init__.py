"""The thesis's metrics (section 4.1); they observe the loop and never change it."""

from unified.metrics.episodes import episode_returns
from unified.metrics.training import TrainingMetrics
from unified.metrics.windows import BestWindow, ReturnTarget, RewardWindows, Window, mean_step_ms

__all__ = [
    "RewardWindows",
    "BestWindow",
    "Window",
    "mean_step_ms",
    "ReturnTarget",
    "episode_returns",
    "TrainingMetrics",
]
