"""Success rate (a goal env's info["is_success"]) is a first-class metric: the env puts it in the TensorDict (the
ending step's own under autoreset), and eval.csv, summary.json, updates.csv and the progress line carry it, for
eval.episodes and for the eval.steps window; envs without it keep their files as they were."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest
import torch

from unified.envs import robotics
from unified.envs.robotics import RoboticsConfig, build_robotics
from unified.loop.progress import Progress
from unified.metrics.training import TrainingMetrics
from unified.report.render import build_report
from unified.sweeps import numeric_keys, objective_value

from conftest import run_config

pytest.importorskip("gymnasium_robotics", reason="gymnasium-robotics is not installed")


@pytest.mark.parametrize("env_id", ["FetchReach-v4", "PointMaze_UMaze-v3"])  # info["is_success"], info["success"]
@pytest.mark.parametrize("max_steps", [None, 1], ids=["mid_episode", "ending_step"])
def test_the_env_reports_is_success_of_its_step(env_id, max_steps):
    """Copy 0's goal moved onto its achieved goal succeeds, copy 1 does not; with max_steps=1 every step ends an
    episode and autoreset replaces the step's info with the reset's, so the flag must be the ending step's own."""
    env = build_robotics(RoboticsConfig(id=env_id, max_steps=max_steps), 2, torch.device("cpu"))
    try:
        env.set_seed(0)
        td = env.reset()
        assert not td["is_success"].any()
        env._env.envs[0].unwrapped.goal = td["achieved_goal"][0].double().numpy().copy()
        td["action"] = torch.zeros(2, *env.action_spec.shape[1:])
        out = env.step(td)["next"]
        assert out["done"].flatten().tolist() == [max_steps == 1] * 2
        assert out["is_success"].flatten().tolist() == [True, False]
    finally:
        env.close()


@pytest.fixture
def copy_zero_succeeds(monkeypatch):
    """Every step of copy 0 succeeds, of the others none: success rates of exactly known values."""
    monkeypatch.setattr(robotics, "_success", lambda info, rows: np.arange(rows) == 0)


GOAL_RUN = [
    "env=robotics",
    "env.id=FetchReach-v4",
    "env.max_steps=8",
    "env.num_envs=2",
    "env.eval_num_envs=2",
    "algo=ppo",
    "algo.steps_per_batch=16",
    "train.frames=64",
    "eval.every=32",
    "metrics.window=16",
    "progress=none",
]


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_success_rate_in_eval_csv_summary_and_updates_with_eval_episodes(tmp_path, copy_zero_succeeds):
    summary = run_config([*GOAL_RUN, "eval.episodes=4"], tmp_path / "run")
    rows = _rows(tmp_path / "run" / "eval.csv")
    assert rows and all(float(row["success_rate"]) == 0.5 for row in rows)  # 2 of the 4 episodes: copy 0's
    assert summary["evaluation"]["success_rate"] == 0.5
    assert summary["evaluation"]["successes"] == [True, True, False, False]
    assert summary["eval"]["last_success_rate"] == 0.5 and summary["eval"]["max_success_rate"] == 0.5
    assert summary["recent_success_rate"] == 0.5  # training: the two copies' episodes alternate
    updates = [row for row in _rows(tmp_path / "run" / "updates.csv") if row["success_rate"]]
    assert updates and all(float(row["success_rate"]) == 0.5 for row in updates)
    # a sweep's objective reads it as any summary.json key
    assert objective_value(summary, "eval.max_success_rate") == 0.5 and "eval.max_success_rate" in numeric_keys(summary)
    # unified-report's table: a success-rate column of its own
    report = build_report([tmp_path / "run"], tmp_path / "report", reps=10)
    table = report.files["table.md"].read_text()
    assert "eval success rate" in table.splitlines()[0] and "| 0.50 |" in table
    assert report.files["success_frames.png"].stat().st_size > 0  # the success-rate figure
    assert "success_frames.png" in report.files["report.md"].read_text()
    with open(report.files["table.csv"]) as fh:
        assert float(next(csv.DictReader(fh))["success_rate"]) == 0.5


def test_success_rate_of_the_eval_steps_window(tmp_path, copy_zero_succeeds):
    summary = run_config([*GOAL_RUN, "eval.steps=16"], tmp_path / "run")  # 2 whole episodes of 8 steps per copy
    rows = _rows(tmp_path / "run" / "eval.csv")
    assert list(rows[0]) == ["window", "frames", "seconds", "reward", "episode_return", "success_rate"]
    assert all(float(row["success_rate"]) == 0.5 for row in rows)
    assert summary["eval"]["last_success_rate"] == 0.5


def test_envs_without_success_keep_their_files(tmp_path):
    summary = run_config(
        ["env=cartpole", "algo=ppo", "train.frames=64", "eval.every=32", "eval.steps=20", "progress=none"],
        tmp_path / "run",
    )
    assert "recent_success_rate" not in summary and "last_success_rate" not in summary["eval"]
    with open(tmp_path / "run" / "eval.csv") as fh:
        assert fh.readline().strip() == "window,frames,seconds,reward,episode_return"
    assert "success_rate" not in json.dumps(summary)
    report = build_report([tmp_path / "run"], tmp_path / "report", reps=10)
    assert "success" not in report.files["table.md"].read_text() and "success_frames.png" not in report.files


def test_progress_line_shows_the_recent_success_rate():
    lines = []
    for success in (0.75, None):
        stream = io.StringIO()
        Progress("log", 100, "sac FetchReach-v4", stream=stream).update(100, 1.0, -3.0, -20.0, 4, success)
        lines.append(stream.getvalue())
    assert "recent episode return -20.0  recent success rate 0.75  ETA" in lines[0]
    assert "success" not in lines[1] and "recent episode return -20.0  ETA" in lines[1]


def test_success_rates_are_checkpointed():
    metrics = TrainingMetrics(2, 4, None, 3)
    dones = torch.tensor([[False, True, False, True], [True, False, False, True]])
    successes = torch.tensor([[False, True, False, False], [False, False, False, True]])
    metrics.add_batch(torch.zeros(2, 4), dones, np.arange(4.0), 8, 1.0, successes)
    # in the order they ended (step by step, then env by env): F, T, F, T; the last 3 kept
    assert list(metrics.recent_successes) == [True, False, True] and metrics.recent_success_rate == 2 / 3
    metrics.add_eval(torch.zeros(2, 4), dones, 8, 1.0, successes)
    restored = TrainingMetrics(2, 4, None, 3)
    restored.load_state_dict(metrics.state_dict())
    assert restored.summary(8, 1.0) == metrics.summary(8, 1.0)
    assert restored.summary(8, 1.0)["eval"]["last_success_rate"] == 0.5
