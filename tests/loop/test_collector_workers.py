"""collector.workers=K: collection in K worker processes (TorchRL's MultiSyncCollector through
`Collector(backend="process", num_collectors=K, sync=True)`). The batch is what one process's collector
yields ([num_envs, T], the same keys); the random phase of off-policy algorithms lasts the same frames;
the workers act with the weights of the latest update; same seed, same run; resume and values that
cannot work are refused in one line."""

from __future__ import annotations

import csv

import pytest
import torch

from unified.common.errors import UserError
from unified.loop.experiment import Experiment

from conftest import TINY, compose_config, load_script, run_config, run_main

# 4 envs x 8 steps: 32-frame batches, 2 envs per worker
DQN = [
    "algo=dqn",
    "env=cartpole",
    "env.num_envs=4",
    "algo.steps_per_batch=8",
    "algo.learning_starts=64",
    "algo.eps_start=0",
    "algo.eps_end=0",
    "progress=none",
]


def rows(run_dir, name: str, column: str) -> list[str]:
    with open(run_dir / name, newline="") as fh:
        return [row[column] for row in csv.DictReader(fh)]


def actions(batch) -> torch.Tensor:
    """The batch's action indices (one-hot or index actions)."""
    action = batch["action"]
    return action.argmax(-1) if action.ndim == batch.ndim + 1 and action.shape[-1] > 1 else action.reshape(batch.shape)


def test_batches_match_one_process_and_workers_get_each_update(tmp_path):
    """The random phase is counted over all workers (64 frames: 2 batches of 32), the batch has one process's
    shape and keys, and the weights and buffers set in this process reach the workers before the next batch."""
    one = Experiment(compose_config(DQN), tmp_path / "one")
    single = one.make_collector()
    try:
        reference = next(iter(single))
    finally:
        single.shutdown()

    exp = Experiment(compose_config([*DQN, "collector.workers=2"]), tmp_path / "two")
    policy = exp.algo.collect_policy
    with torch.no_grad():
        for p in policy.parameters():
            p.zero_()  # equal Q-values: greedy picks action 0
    collector = exp.make_collector()
    batches = iter(collector)
    try:
        first = next(batches)
        assert first.shape == reference.shape == (4, 8)
        assert set(first.keys(True, True)) == set(reference.keys(True, True))
        assert actions(first).unique().numel() == 2  # random phase
        assert actions(next(batches)).unique().numel() == 2
        assert (actions(next(batches)) == 0).all()  # the policy, from its third batch
        # the rows of two workers come from differently seeded envs
        assert not torch.equal(first["observation"][0], first["observation"][2])
        with torch.no_grad():
            bias = [p for name, p in policy.named_parameters() if name.endswith("bias") and p.shape == (2,)][-1]
            bias[1] = 1.0  # now action 1 has the larger Q-value
        assert (actions(next(batches)) == 1).all()
        exp.algo.egreedy.eps.fill_(1.0)  # a buffer (the exploration state): sent too
        assert actions(next(batches)).unique().numel() == 2
    finally:
        batches.close()
        collector.shutdown()


def test_same_seed_same_results_with_workers(tmp_path):
    overrides = ["algo=ppo", "env=cartpole_seed", "env.num_envs=4", "collector.workers=2", *TINY, "train.frames=1024"]
    run_config([*overrides, "seed=3"], tmp_path / "a")
    run_config([*overrides, "seed=3"], tmp_path / "b")
    run_config([*overrides, "seed=4"], tmp_path / "c")
    a = rows(tmp_path / "a", "metrics.csv", "reward")
    assert len(a) > 5
    assert a == rows(tmp_path / "b", "metrics.csv", "reward")
    assert rows(tmp_path / "a", "eval.csv", "reward") == rows(tmp_path / "b", "eval.csv", "reward")
    assert a != rows(tmp_path / "c", "metrics.csv", "reward")


@pytest.mark.parametrize(
    "overrides",
    [
        ["algo=ppo", "env=cartpole"],
        ["algo=reinforce", "env=cartpole", "network=lstm"],  # the workers' envs get the LSTM's primer and InitTracker
        [
            "algo=sac",
            "env=pendulum",
            "algo.learning_starts=128",
            "algo.updates_per_batch=2",
        ],  # a random phase, then the policy
    ],
    ids=["ppo", "reinforce-lstm", "sac"],
)
def test_trains_with_two_workers(tmp_path, overrides):
    summary = run_config(
        [*overrides, "env.num_envs=4", "algo.steps_per_batch=16", "collector.workers=2", *TINY], tmp_path / "run"
    )
    assert summary["frames"] == 512
    assert len(rows(tmp_path / "run", "updates.csv", "frames")) == 512 // 64


def test_resume_with_workers_is_refused_in_one_line(tmp_path):
    run_dir = tmp_path / "run"
    run_config(
        [
            "algo=ppo",
            "env=cartpole",
            "env.num_envs=2",
            "algo.steps_per_batch=16",
            "collector.workers=2",
            *TINY,
            "train.frames=64",
        ],
        run_dir,
    )
    with pytest.raises(UserError) as info:
        run_config(["resume=true", "train.frames=128"], run_dir)
    message = str(info.value)
    assert "\n" not in message and message.startswith("collector.workers=2 cannot resume exactly;"), message
    assert f"checkpoint.load={run_dir}" in message


@pytest.mark.parametrize(
    "overrides, expected",
    [
        (["collector.workers=0"], "collector.workers=0 must be in [1, 64]"),
        (["collector.workers=-2"], "collector.workers=-2 must be in [1, 64]"),
        (["collector.workers=1000"], "collector.workers=1000 must be in [1, 64]"),
        (
            ["env.num_envs=4", "collector.workers=3"],
            "collector.workers=3 cannot be used here: it must divide env.num_envs=4",
        ),
    ],
    ids=["zero", "negative", "huge", "not-a-divisor"],
)
def test_bad_values_are_refused_in_one_line_exit_2(tmp_path, overrides, expected):
    result = run_main("env=cartpole", "train.frames=64", "progress=none", *overrides, cwd=tmp_path)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert expected in lines[0], lines[0]


def test_an_algorithm_that_declares_it_cannot_is_refused(tmp_path, monkeypatch):
    from unified.algorithms import ALGORITHMS

    monkeypatch.setattr(ALGORITHMS["ppo"].target, "collects_in_workers", False)
    with pytest.raises(
        UserError, match=r"^collector.workers=2 cannot be used here: algo=ppo changes its collection policy"
    ):
        Experiment(
            compose_config(["algo=ppo", "env=cartpole", "env.num_envs=4", "collector.workers=2"]), tmp_path / "run"
        )


def test_only_dagger_declares_it_cannot():
    from unified.algorithms import ALGORITHMS

    assert [name for name in ALGORITHMS if not ALGORITHMS[name].target.collects_in_workers] == [
        "dagger"
    ]  # its beta is a plain attribute


def test_bench_collectors_quick_prints_the_table(capsys):
    load_script("bench_collectors").main(["--quick", "--markdown", "--cases", "cartpole_ppo", "--workers", "1", "2"])
    out = capsys.readouterr().out
    assert "| case | envs x steps | workers=1 frames/s | workers=2 frames/s | 2 vs 1 |" in out
    row = next(line for line in out.splitlines() if line.startswith("| cartpole_ppo |"))
    cells = [cell.strip() for cell in row.strip("|").split("|")]
    assert cells[1] == "16 x 128" and float(cells[2].replace(",", "")) > 0 and float(cells[4].rstrip("x")) > 0
