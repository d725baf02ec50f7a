"""Same config and seed, same results on CPU; another seed, other results."""

from __future__ import annotations

import csv

import pytest

from conftest import TINY, run_config


def rewards(run_dir):
    with open(run_dir / "metrics.csv") as fh:
        return [row["reward"] for row in csv.DictReader(fh)]


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_same_seed_same_metrics(tmp_path, algo):
    overrides = [f"algo={algo}", "env=cartpole_seed", *TINY, "train.frames=2048"]  # episode ends show in rewards
    if algo == "dqn":
        overrides.append("algo.learning_starts=256")
    run_config(overrides + ["seed=3"], tmp_path / "a")
    run_config(overrides + ["seed=3"], tmp_path / "b")
    run_config(overrides + ["seed=4"], tmp_path / "c")
    assert len(rewards(tmp_path / "a")) > 5
    assert rewards(tmp_path / "a") == rewards(tmp_path / "b")
    assert rewards(tmp_path / "a") != rewards(tmp_path / "c")
