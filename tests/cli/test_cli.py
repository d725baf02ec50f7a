"""`unified-run` as a user runs it: defaults, overrides, sweeps, kill and resume, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import torch

from conftest import ROOT, TINY, UNIFIED_RUN, outputs, run_cli, run_main, with_switches


def run_dirs(root: Path) -> list[Path]:
    return sorted(p.parent for p in root.rglob("config.yaml"))


def test_defaults_train_and_print_the_thesis_table(tmp_path):
    result = run_cli("train.frames=2048", "eval.every=1024", "progress=log", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "| cartpole_seed | ppo |" in result.stdout
    assert "frames/s" in result.stderr  # log lines when not a terminal
    (run,) = run_dirs(tmp_path / "outputs")
    summary = json.loads((run / "summary.json").read_text())
    assert summary["frames"] >= 2048 and summary["env"] == "cartpole_seed"
    assert {"max_reward", "steps_to_max", "time_to_max", "mean_step_ms", "seconds", "seed"} <= set(summary)
    assert "end_penalty: -50.0" in (run / "config.yaml").read_text()


def test_overrides_reach_the_run(tmp_path):
    result = run_cli(
        "algo=dqn", "env=cartpole", "seed=7", "algo.lr=0.01", "algo.learning_starts=64", *TINY, cwd=tmp_path
    )
    assert result.returncode == 0, result.stderr
    (run,) = run_dirs(tmp_path / "outputs")
    config = (run / "config.yaml").read_text()
    assert "seed: 7" in config and "lr: 0.01" in config and "name: dqn" in config


def test_multirun_over_two_seeds_gives_one_folder_per_run(tmp_path):
    result = run_cli("-m", "seed=0,1", "env=cartpole", *TINY, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    runs = run_dirs(tmp_path / "multirun")
    assert len(runs) == 2
    assert "seed=0" in runs[0].name.split(",") and "seed=1" in runs[1].name.split(",")  # named by overrides
    seeds = [json.loads((p / "summary.json").read_text())["seed"] for p in runs]
    assert seeds == [0, 1]


def test_joblib_launcher_runs_a_sweep_in_parallel_processes(tmp_path):
    result = run_cli(
        "-m", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "algo=ppo,dqn", "env=cartpole", *TINY, cwd=tmp_path
    )
    assert result.returncode == 0, result.stderr
    runs = run_dirs(tmp_path / "multirun")
    assert sorted(json.loads((p / "summary.json").read_text())["algo"] for p in runs) == ["dqn", "ppo"]
    assert all("hydra" not in p.name for p in runs)  # the launcher choice does not rename the run folders


def test_help_lists_the_groups_and_cfg_prints_the_config(tmp_path):
    result = run_cli("--help", cwd=tmp_path)
    assert result.returncode == 0
    for group in ("env:", "algo:", "network:", "metrics:", "logger:"):
        assert group in result.stdout
    assert "cartpole_seed" in result.stdout and "dqn" in result.stdout
    cfg = run_cli("algo=dqn", "--cfg", "job", cwd=tmp_path)
    assert cfg.returncode == 0 and "target_network: true" in cfg.stdout


BAD_INPUTS = [
    (["env=nope"], "unknown env=nope; options: "),
    (["algo=nope"], "unknown algo=nope; options: "),
    (["network=nope"], "unknown network=nope; options: "),
    (["algo=dqn", "env=gym", "env.id=Pendulum-v1"], "needs discrete actions"),
    (["algo=dqn", "network=lstm"], "does not work with network=lstm"),
    (["train.frames=0"], "train.frames=0 must be positive"),
    (["train.frames=-5"], "must be positive"),
    (["train.frames=many"], "train.frames"),
    (["algo.no_such_key=1"], "no_such_key"),
    (["mode=eval"], "checkpoint.load"),
    (["mode=eval", "checkpoint.load=/no/such/checkpoint"], "no such file"),
    (["env=gym", "env.id=NoSuchEnv-v0"], "NoSuchEnv"),
    (["train.stop_at_target=eval"], "metrics.target_return"),
]


@pytest.mark.parametrize("args,expected", BAD_INPUTS, ids=[" ".join(a) for a, _ in BAD_INPUTS])
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, expected):
    result = run_main(
        *args,
        "train.frames=256" if not any(a.startswith("train.frames") for a in args) else "progress=none",
        cwd=tmp_path,
    )
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("unified-run: error:") and expected in lines[0]
    assert "Traceback" not in result.stderr
    assert not run_dirs(tmp_path)  # no run folder left behind


CONF = ROOT / "conf"

# an unknown option of each group the user picks from: the one line keeps Hydra's list of the options
UNKNOWN_OPTIONS = [
    ("algo", "ppoo"),
    ("env", "cartpol"),
    ("network", "transformer"),
    ("experiment", "cartpole"),
    ("logger", "visdom"),
]


@pytest.mark.parametrize("group,name", UNKNOWN_OPTIONS, ids=[g for g, _ in UNKNOWN_OPTIONS])
def test_an_unknown_option_lists_the_groups_options(tmp_path, group, name):
    result = run_main(f"{group}={name}", "train.frames=256", cwd=tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    options = sorted(p.stem for p in (CONF / group).glob("*.yaml"))  # conf/GROUP/: no schema/* entries
    assert lines == [f"unified-run: error: unknown {group}={name}; options: {', '.join(options)}"]
    assert not run_dirs(tmp_path)


def test_an_unknown_algo_names_the_options_in_the_issues_words(tmp_path):
    result = run_main("algo=ppoo", cwd=tmp_path)
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "unified-run: error: unknown algo=ppoo; options: a2c, bc, dagger, ddpg, dqn, gail, ppo, reinforce, sac, td3"
    )


def test_an_unknown_option_in_a_sweep_is_one_line(tmp_path):
    result = run_main("-m", "algo=ppoo,dqn", "env=cartpole", *TINY, cwd=tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "unknown algo=ppoo; options: a2c, bc," in lines[0], result.stderr
    assert "Traceback" not in result.stderr
    assert not list(tmp_path.iterdir())  # no sweep folder: no trial ran


def test_checkpoint_of_another_algo_and_corrupt_checkpoint(tmp_path):
    ok = run_main("env=cartpole", *TINY, "hydra.run.dir=first", cwd=tmp_path)
    assert ok.returncode == 0, ok.stderr
    other = run_main("env=cartpole", "algo=dqn", "mode=eval", "checkpoint.load=first", *TINY, cwd=tmp_path)
    assert other.returncode == 2 and "algo=ppo" in other.stderr and len(other.stderr.strip().splitlines()) == 1
    latest = (tmp_path / "first" / "checkpoints" / "latest").read_text().strip()
    state = tmp_path / "first" / "checkpoints" / latest / "state.pt"
    state.write_bytes(state.read_bytes()[:100])  # truncated
    corrupt = run_main("env=cartpole", "mode=eval", "checkpoint.load=first", *TINY, cwd=tmp_path)
    assert corrupt.returncode == 2 and "corrupt" in corrupt.stderr and "Traceback" not in corrupt.stderr


def test_an_earlier_run_folder_is_never_overwritten(tmp_path):
    first = run_main("env=cartpole", *TINY, "hydra.run.dir=same", cwd=tmp_path)
    assert first.returncode == 0
    before = {p: p.read_bytes() for p in (tmp_path / "same").rglob("*") if p.is_file()}
    again = run_main("env=cartpole", *TINY, "seed=3", "hydra.run.dir=same", cwd=tmp_path)
    assert again.returncode == 2 and "already holds a run" in again.stderr
    after = {p: p.read_bytes() for p in (tmp_path / "same").rglob("*") if p.is_file()}
    assert before == after


def test_sigkilled_run_resumes_exactly(tmp_path):
    """A real SIGKILL at whatever point the run has reached past its second checkpoint; `resume=true`
    alone then writes what the uninterrupted run writes (tests/loop/test_resume.py kills at chosen points)."""
    budget = 10_240  # whole batches of 8 envs x 32 steps
    args = [
        "env=cartpole",
        "algo=dqn",
        f"train.frames={budget}",
        "checkpoint.every=1024",
        "eval.every=2048",
        "eval.steps=100",
        "metrics.window=100",
        "progress=none",
    ]
    proc = subprocess.Popen(
        [UNIFIED_RUN, *with_switches(args), "hydra.run.dir=run"],  # as the uninterrupted run_cli below
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONHASHSEED": "0"},
    )
    latest = tmp_path / "run" / "checkpoints" / "latest"
    deadline = time.time() + 120
    while (
        time.time() < deadline
        and proc.poll() is None
        and not (latest.exists() and latest.read_text().strip() >= "ckpt_000000002048")
    ):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert latest.exists(), "no checkpoint before the kill"
    assert not (tmp_path / "run" / "summary.json").exists(), "the run finished before it was killed"
    resumed = run_cli("resume=true", "hydra.run.dir=run", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    full = run_cli(*args, "hydra.run.dir=full", cwd=tmp_path)
    assert full.returncode == 0, full.stderr
    a, b = outputs(tmp_path / "run"), outputs(tmp_path / "full")
    assert a["frames"] == b["frames"] == budget
    for key in ("metrics", "eval", "updates"):
        assert a[key] == b[key], key
    assert all(torch.equal(a["weights"]["loss"][k], v) for k, v in b["weights"]["loss"].items())


def test_resume_with_another_config_is_refused(tmp_path):
    first = run_main("env=cartpole", *TINY, "hydra.run.dir=run", cwd=tmp_path)
    assert first.returncode == 0
    other = run_main("env=cartpole", *TINY, "algo.lr=0.5", "resume=true", "hydra.run.dir=run", cwd=tmp_path)
    assert other.returncode == 2 and "algo.lr" in other.stderr
