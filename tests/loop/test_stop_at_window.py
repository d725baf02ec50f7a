"""train.stop_at_window (unified/loop/experiment.py, docs/metrics.md): a run ends after the batch in which
a training window first reached the given reward; scripts/bench_thesis.py --stop-at-max passes the
thesis's max reward of each row as that value. Tiny budgets: windows of 16 steps, 512 frames."""

from __future__ import annotations

import csv
import json

from omegaconf import OmegaConf

from conftest import load_script, run_config

BASE = [
    "env=cartpole",
    "algo=ppo",
    "env.num_envs=4",
    "algo.steps_per_batch=32",
    "metrics.window=16",
    "train.frames=2048",
    "eval.every=0",
    "checkpoint.every=1000000",
    "progress=none",
    "seed=0",
]


def windows(run_dir) -> list[float]:
    with open(run_dir / "metrics.csv") as fh:
        return [float(r["reward"]) for r in csv.DictReader(fh)]


def test_run_stops_after_the_batch_whose_window_reaches_the_value(tmp_path):
    # CartPole-v1 scores 1 per step: a window of 16 steps scores at most 16, and the first one closes
    # in the first batch of 32 steps per env, so a reachable low value stops the run after one batch
    summary = run_config([*BASE, "train.stop_at_window=1"], tmp_path / "low")
    assert summary["frames"] == 4 * 32 and summary["windows"] == 2
    assert summary["max_reward"] >= 1
    # a value no window can reach: the whole frame budget
    summary = run_config([*BASE, "train.stop_at_window=17"], tmp_path / "high")
    assert summary["frames"] == 2048 and max(windows(tmp_path / "high")) < 17


def test_stop_at_window_is_checked_against_the_best_window_within_the_tie_tolerance(tmp_path):
    full = run_config(BASE, tmp_path / "full")
    best = full["max_reward"]
    stopped = run_config([*BASE, f"train.stop_at_window={best - 5e-10}"], tmp_path / "stopped")
    assert stopped["max_reward"] == best and stopped["steps_to_max"] == full["steps_to_max"]
    # stopped at the end of the batch holding that first window
    assert full["steps_to_max"] <= stopped["frames"] < full["steps_to_max"] + 4 * 32


def test_bench_stop_at_max_passes_the_rows_max_reward(tmp_path, capsys):
    bench = load_script("bench_thesis")
    # Table 5's PPO row: max 750 (a 1000-step window); a 1024-frame budget stops well before that
    bench.main(
        ["--table", "5", "--frames", "1024", "--seeds", "1", "--algos", "ppo", "--stop-at-max", "--out", str(tmp_path)]
    )
    capsys.readouterr()
    cfg = OmegaConf.load(tmp_path / "ppo" / "seed0" / "config.yaml")
    assert cfg.train.stop_at_window == 750.0 and cfg.train.frames == 1024 and cfg.train.seconds is None
    assert json.loads((tmp_path / "results.json").read_text())["stop_at_max"] is True
