"""Learning tests: each agent really learns CartPole-v1 (fixed seed, fixed frame budget).

The runs stop as soon as an evaluation (1000 greedy steps from a fixed seed: two full episodes
when the pole stays up) averages 475 or more; the assertion is on the summary that run wrote.
Budgets are ~2x the frames seeds 0-2 needed while tuning (PPO 6-8k, DQN 14-22k).
"""

from __future__ import annotations

import pytest

from conftest import run_config

pytestmark = pytest.mark.learning

STOP_AT_475 = ["train.stop_at_target=eval", "checkpoint.every=1000000", "progress=none", "seed=0"]


@pytest.mark.parametrize("experiment, frames, eval_every", [("cartpole_ppo", 30_000, 1024), ("cartpole_dqn", 50_000, 2000)])
def test_reaches_475_on_cartpole_v1(tmp_path, experiment, frames, eval_every):
    summary = run_config([f"experiment={experiment}", f"train.frames={frames}", f"eval.every={eval_every}", *STOP_AT_475], tmp_path / "run")
    assert summary["eval"]["max_episode_return"] >= 475, summary["eval"]
    assert summary["target_return"]["eval"] is not None and summary["frames"] < frames  # stopped by the target, not the budget
