"""device=cuda end to end: tiny runs of each kind of algorithm with the networks and the replay buffer on the GPU,
a checkpoint written there and evaluated on the CPU. Skipped without a CUDA device (scripts/gpu_check.sh runs
them on a GPU machine)."""

from __future__ import annotations

import json

import pytest
import torch

from conftest import TINY, run_config

pytestmark = [
    pytest.mark.cuda,
    pytest.mark.skipif(
        not torch.cuda.is_available(), reason="no CUDA device on this machine (scripts/gpu_check.sh runs these)"
    ),
]

RUNS = {
    "catch_ppo_cnn": ["env=catch", "algo=ppo", "env.num_envs=8", "algo.steps_per_batch=16"],
    "cartpole_dqn": ["env=cartpole", "algo=dqn", "algo.learning_starts=64"],
    "pendulum_td3": [
        "env=pendulum",
        "algo=td3",
        "env.num_envs=2",
        "algo.learning_starts=64",
        "algo.steps_per_batch=16",
    ],
    "halfcheetah_sac": [
        "env=halfcheetah",
        "algo=sac",
        "env.num_envs=2",
        "algo.learning_starts=64",
        "algo.steps_per_batch=16",
    ],
    "catch_reinforce_lstm": ["env=catch", "algo=reinforce", "network=lstm", "env.num_envs=4"],
}


@pytest.mark.parametrize("overrides", RUNS.values(), ids=RUNS.keys())
def test_a_tiny_run_on_cuda(tmp_path, overrides):
    summary = run_config([*overrides, *TINY, "device=cuda"], tmp_path / "run")
    assert summary["frames"] >= 512
    assert (tmp_path / "run" / "checkpoints").is_dir()


def test_a_cuda_checkpoint_resumes_on_cuda_and_evaluates_on_the_cpu(tmp_path):
    train = ["env=cartpole", "algo=ppo", "env.num_envs=4", "algo.steps_per_batch=16", *TINY, "device=cuda"]
    run_config(train, tmp_path / "run")
    resumed = run_config(["resume=true", "train.frames=768"], tmp_path / "run")
    assert resumed["frames"] >= 768
    evaluated = run_config(
        ["mode=eval", f"checkpoint.load={tmp_path / 'run'}", "eval.steps=50", "progress=none", "device=cpu"],
        tmp_path / "eval",
    )
    assert json.loads((tmp_path / "eval" / "summary.json").read_text())["frames"] == evaluated["frames"]
