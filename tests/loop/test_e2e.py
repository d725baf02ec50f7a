"""A tiny end-to-end run for every algorithm x action type x network it accepts (parametrized over
the registries: a newly registered algorithm or network is tested here the moment it exists)."""

from __future__ import annotations

import csv
import json

import pytest

from unified.algorithms import ALGORITHMS
from unified.algorithms.base import accepted_networks
from unified.networks import NETWORKS

from conftest import TINY, run_config

# One small env per action type, and a pixel one for networks that need images (Catch at the Nature
# CNN's smallest screen; Pendulum rendered to 36x36 grey frames).
ENVS = {"discrete": ["env=cartpole"], "continuous": ["env=gym", "env.id=Pendulum-v1", "env.num_envs=4"]}
PIXEL_ENVS = {
    "discrete": ["env=catch", "env.size=36", "env.num_envs=4"],
    "continuous": ["env=gym", "env.id=Pendulum-v1", "env.num_envs=2", "env.pixels=true", "env.image_size=36"],
}

# dict observations (network=dict): a goal env per action type
DICT_ENVS = {
    "discrete": ["env=bitflip", "env.num_envs=4"],
    "continuous": ["env=robotics", "env.id=PointMaze_UMaze-v3", "env.num_envs=2"],
}


def cases():
    for entry in ALGORITHMS.entries():
        cls = entry.target
        if cls.needs_demonstrations:
            continue
        for action, env in ENVS.items():
            supported = cls.supports_discrete() if action == "discrete" else cls.supports_continuous()
            if not supported:
                continue
            for network in accepted_networks(cls):
                kind = NETWORKS[network].target
                envs = DICT_ENVS if kind.takes_dicts else PIXEL_ENVS if kind.image_input else ENVS
                yield pytest.param(entry.name, envs[action], network, id=f"{entry.name}-{action}-{network}")


@pytest.mark.parametrize("algo,env,network", list(cases()))
def test_tiny_run_writes_metrics_and_summary(tmp_path, algo, env, network):
    run_dir = tmp_path / "run"
    overrides = [f"algo={algo}", f"network={network}", *env, *TINY]
    if NETWORKS[network].target.image_input:
        overrides.append("network.hidden=[64]")
    if not ALGORITHMS[algo].target.on_policy():
        overrides.append("algo.learning_starts=64")  # so that the tiny budget reaches the updates
    summary = run_config(overrides, run_dir)
    assert summary["frames"] >= 512
    with open(run_dir / "metrics.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and set(rows[0]) == {"window", "frames", "seconds", "reward"}
    saved = json.loads((run_dir / "summary.json").read_text())
    assert saved["max_reward"] == max(float(r["reward"]) for r in rows)
    assert (run_dir / "config.yaml").is_file()
    assert (run_dir / "checkpoints" / "latest").is_file()
