"""Learning tests: each agent really learns CartPole-v1 (fixed seed, fixed frame budget).

The runs stop as soon as an evaluation (greedy, from a fixed seed: two envs side by side for 500 steps,
two full episodes when the pole stays up) averages 475 or more; the assertion is on the summary that
run wrote. Budgets are ~2x the frames seeds 0-2 needed while tuning (PPO 6-8k, DQN 14-22k; with this
evaluation PPO 14-23k, DQN 16-22k, seed 0 stopping at the same frames as with one env for 1000 steps,
which made twice the policy calls).
"""

from __future__ import annotations

import pytest

from conftest import run_config

pytestmark = pytest.mark.learning

STOP_AT_475 = [
    "eval.steps=500",
    "env.eval_num_envs=2",
    "train.stop_at_target=eval",
    "checkpoint.every=1000000",
    "progress=none",
    "seed=0",
]


@pytest.mark.parametrize(
    "experiment, frames, eval_every", [("cartpole_ppo", 30_000, 1024), ("cartpole_dqn", 50_000, 2000)]
)
def test_reaches_475_on_cartpole_v1(tmp_path, experiment, frames, eval_every):
    summary = run_config(
        [f"experiment={experiment}", f"train.frames={frames}", f"eval.every={eval_every}", *STOP_AT_475],
        tmp_path / "run",
    )
    assert summary["eval"]["max_episode_return"] >= 475, summary["eval"]
    assert (
        summary["target_return"]["eval"] is not None and summary["frames"] < frames
    )  # stopped by the target, not the budget
