"""Resume reproduces the uninterrupted run: a run killed at any point (before its first checkpoint,
between checkpoints, while writing one, after the last one) and resumed with `resume=true` writes the
same metrics.csv rewards, updates.csv losses, eval.csv and final weights as the same run never
stopped (timing columns aside). A kill is simulated in-process by an exception that nothing catches,
raised where the run would die; what it leaves on disk is what SIGKILL leaves there."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import torch

from unified.algorithms import ALGORITHMS
from unified.loop import checkpoint as ckpt
from unified.loop.experiment import Experiment

from conftest import UNIFIED_RUN, outputs, run_cli, run_config, with_switches

# 16 batches of 64 frames; a checkpoint every 4 batches, an evaluation every 3
BASE = [
    "train.frames=1024",
    "env.num_envs=4",
    "algo.steps_per_batch=16",
    "checkpoint.every=256",
    "checkpoint.every_seconds=null",
    "eval.every=192",
    "eval.steps=40",
    "metrics.window=16",
    "progress=none",
]


class Killed(BaseException):
    """The process dies here: no handler, no final checkpoint."""


def assert_same(a: dict, b: dict) -> None:
    for key in ("metrics", "eval", "updates", "frames", "windows", "max_reward", "steps_to_max"):
        assert a[key] == b[key], key
    assert a["weights"].keys() == b["weights"].keys()
    for name, params in a["weights"].items():
        assert params.keys() == b["weights"][name].keys()
        for key, value in params.items():
            assert torch.equal(value, b["weights"][name][key]), (name, key)


def kill_at_update(monkeypatch, algo: str, n: int) -> None:
    """The run dies as its n-th update starts (its batch collected, not learned from)."""
    cls = ALGORITHMS[algo].target
    update, calls = cls.update, [0]

    def dying(self, *args, **kwargs):
        calls[0] += 1
        if calls[0] == n:
            raise Killed
        return update(self, *args, **kwargs)

    monkeypatch.setattr(cls, "update", dying)


def kill_in_checkpoint_write(monkeypatch, n: int) -> None:
    """The run dies inside its n-th checkpoint write, after the files, before the rename."""
    fsync, calls = ckpt.fsync_path, [0]

    def dying(path):
        if Path(path).name.startswith(".ckpt_"):
            calls[0] += 1
            if calls[0] == n:
                raise Killed
        fsync(path)

    monkeypatch.setattr(ckpt, "fsync_path", dying)


def kill_after_last_checkpoint(monkeypatch) -> None:
    monkeypatch.setattr(Experiment, "finish", lambda self: (_ for _ in ()).throw(Killed()))


def killed_and_resumed(tmp_path, monkeypatch, overrides: list[str], kill) -> Path:
    run_dir = tmp_path / "killed"
    with monkeypatch.context() as m:
        kill(m)
        with pytest.raises(Killed):
            run_config(overrides, run_dir)
    assert not (run_dir / "summary.json").exists()
    run_config(["resume=true"], run_dir)  # the run's own config.yaml: nothing repeated
    assert not list((run_dir / "checkpoints").glob(".*tmp*")), "a killed checkpoint write was left behind"
    return run_dir


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """Each config's uninterrupted run, trained once per module."""
    cache = {}

    def run(overrides: tuple[str, ...]) -> dict:
        if overrides not in cache:
            run_dir = tmp_path_factory.mktemp("full")
            run_config(list(overrides), run_dir / "run")
            cache[overrides] = outputs(run_dir / "run")
        return cache[overrides]

    return run


KILLS = {
    "before_first_checkpoint": lambda m, algo: kill_at_update(m, algo, 3),
    "between_checkpoints": lambda m, algo: kill_at_update(m, algo, 7),
    "near_the_end": lambda m, algo: kill_at_update(m, algo, 15),
    "in_a_checkpoint_write": lambda m, algo: kill_in_checkpoint_write(m, 2),
    "after_the_last_checkpoint": lambda m, algo: kill_after_last_checkpoint(m),
}

# the algorithms the issue names, each at every kill point
MAIN = {
    "ppo": ["algo=ppo", "env=cartpole_seed"],
    "dqn": ["algo=dqn", "env=cartpole_seed", "algo.learning_starts=128"],
    "sac": ["algo=sac", "env=ballbalance", "algo.learning_starts=128", "algo.batch_size=32"],
    "reinforce_lstm": ["algo=reinforce", "env=cartpole_seed", "network=lstm"],
}


# PPO at every kill point; the others where their own state matters most (a buffer, a write, the end)
@pytest.mark.parametrize(
    "name,kill",
    [("ppo", kill) for kill in KILLS]
    + [
        (name, kill)
        for name in MAIN
        if name != "ppo"
        for kill in ("between_checkpoints", "in_a_checkpoint_write", "after_the_last_checkpoint")
    ],
)
def test_killed_run_resumes_exactly(tmp_path, monkeypatch, uninterrupted, name, kill):
    overrides = [*BASE, *MAIN[name]]
    algo = MAIN[name][0].split("=")[1]
    resumed = killed_and_resumed(tmp_path, monkeypatch, overrides, lambda m: KILLS[kill](m, algo))
    assert_same(outputs(resumed), uninterrupted(tuple(overrides)))


# the other algorithms and env families, killed between checkpoints
OTHERS = {
    "a2c_replay": ["algo=a2c", "env=cartpole_seed", "algo.replay=true"],
    "ddpg": ["algo=ddpg", "env=pendulum", "algo.learning_starts=128", "algo.batch_size=32"],
    "td3": ["algo=td3", "env=pendulum", "algo.learning_starts=128", "algo.batch_size=32"],
    "sac_gymnasium": ["algo=sac", "env=pendulum", "algo.learning_starts=128", "algo.batch_size=32"],
    "dqn_pixels": [
        "algo=dqn",
        "env=catch",
        "network=cnn",
        "algo.learning_starts=128",
        "algo.buffer_size=2000",
        "algo.batch_size=16",
    ],
    "ppo_driving": [
        "algo=ppo",
        "env=driving",
        "network=cnn",
        "env.num_envs=2",
        "algo.steps_per_batch=32",
        "algo.epochs=1",
    ],
    "ppo_frame_stack": ["algo=ppo", "env=cartpole_seed", "env.frame_stack=3"],
}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    """A tiny PPO expert's demonstrations on CartPole (the imitation algorithms learn from it)."""
    root = tmp_path_factory.mktemp("demos")
    run_config(["env=cartpole", "algo=ppo", "train.frames=512", "eval.every=0", "progress=none"], root / "expert")
    recorded = run_config(
        ["env=cartpole", "mode=record", f"checkpoint.load={root / 'expert'}", "record.frames=512", "progress=none"],
        root / "record",
    )
    return Path(recorded["dataset"])


IMITATION = {
    "gail": ["algo=gail", "env=cartpole"],
    "gail_without_bc": ["algo=gail", "env=cartpole", "algo.bc_warmstart=false"],
    "bc": ["algo=bc", "env=cartpole"],
    "dagger": ["algo=dagger", "env=cartpole", "algo.aggregate_every=64"],
}


@pytest.mark.parametrize(
    "name,kill",
    [("gail", kill) for kill in KILLS]
    + [
        (name, kill)
        for name in IMITATION
        if name != "gail"
        for kill in ("between_checkpoints", "in_a_checkpoint_write")
    ],
)
def test_imitation_runs_resume_exactly(tmp_path, monkeypatch, uninterrupted, dataset, name, kill):
    overrides = [*BASE, *IMITATION[name], f"algo.dataset={dataset}"]
    algo = IMITATION[name][0].split("=")[1]
    resumed = killed_and_resumed(tmp_path, monkeypatch, overrides, lambda m: KILLS[kill](m, algo))
    assert_same(outputs(resumed), uninterrupted(tuple(overrides)))


@pytest.mark.parametrize("name", list(OTHERS))
def test_other_algorithms_and_envs_resume_exactly(tmp_path, monkeypatch, uninterrupted, name):
    overrides = [*BASE, *OTHERS[name]]
    algo = OTHERS[name][0].split("=")[1]
    resumed = killed_and_resumed(tmp_path, monkeypatch, overrides, lambda m: kill_at_update(m, algo, 7))
    assert_same(outputs(resumed), uninterrupted(tuple(overrides)))


# SAC one frame per batch with 600 random frames first, collected by unified.fast.collector in batches that end
# where an evaluation (every 192) or a checkpoint (every 256) is due: [0, 192], [192, 256], [256, 384], [384, 512],
# [512, 576], [576, 596], then [596, 600] and 42 one-frame batches of 4 envs
RANDOM_PHASE = [
    *(o for o in BASE if not o.startswith("algo.steps_per_batch")),
    "train.frames=768",
    "algo=sac",
    "env=pendulum",
    "algo.steps_per_batch=1",
    "algo.learning_starts=600",
    "algo.batch_size=32",
]


@pytest.mark.parametrize("kill", ["in_the_random_phase", "after_it", "in_a_checkpoint_write"])
def test_a_run_killed_in_or_after_its_random_phase_resumes_exactly(tmp_path, monkeypatch, uninterrupted, kill):
    how = {
        "in_the_random_phase": lambda m: kill_at_update(m, "sac", 3),  # resumes from the checkpoint at 256
        "after_it": lambda m: kill_at_update(m, "sac", 20),  # from the one at 512
        "in_a_checkpoint_write": lambda m: kill_in_checkpoint_write(m, 2),
    }[kill]
    resumed = killed_and_resumed(tmp_path, monkeypatch, RANDOM_PHASE, how)
    assert_same(outputs(resumed), uninterrupted(tuple(RANDOM_PHASE)))


def test_resume_alone_takes_the_runs_config_and_budget_keys_extend_it(tmp_path):
    overrides = [*BASE, "env=cartpole", "algo=dqn", "algo.learning_starts=128"]
    run_config(overrides, tmp_path / "run")
    summary = run_config(["resume=true", "train.frames=2048"], tmp_path / "run")
    assert summary["frames"] == 2048 and summary["algo"] == "dqn"
    from unified.config.run_folder import load_run_config

    assert load_run_config(tmp_path / "run").train.frames == 2048  # a second resume=true alone keeps the new budget
    again = run_config(["resume=true"], tmp_path / "run")
    assert again["frames"] == 2048


def test_resume_refuses_a_key_that_would_change_the_run(tmp_path):
    from unified.common.errors import UserError

    overrides = [*BASE, "env=cartpole"]
    run_config(overrides, tmp_path / "run")
    run_config([*overrides, "resume=true"], tmp_path / "run")  # repeating the run's own overrides is fine
    with pytest.raises(UserError, match=r"algo\.lr cannot change") as err:
        run_config(["resume=true", "algo.lr=0.5"], tmp_path / "run")
    assert "\n" not in str(err.value)
    with pytest.raises(UserError, match="algo cannot change"):
        run_config(["resume=true", "algo=dqn"], tmp_path / "run")


def test_checkpoints_also_come_by_wall_clock(tmp_path, monkeypatch):
    """checkpoint.every_seconds, with a fake clock: 100 s pass per batch of 64 frames, a checkpoint every 250 s."""
    original = Experiment.train

    def train(self, *args, **kwargs):
        self.clock = lambda: self.frames * 100 / 64
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Experiment, "train", train)
    saves = []
    save = ckpt.save_checkpoint
    monkeypatch.setattr(
        ckpt, "save_checkpoint", lambda run_dir, frames, *a, **k: saves.append(frames) or save(run_dir, frames, *a, **k)
    )
    run_config(
        [*BASE, "env=cartpole", "checkpoint.every=1000000", "checkpoint.every_seconds=250", "checkpoint.keep=100"],
        tmp_path / "run",
    )
    assert saves == [192, 384, 576, 768, 960, 1024]  # every third batch (300 s >= 250 s), and at the end


def test_resume_before_the_first_checkpoint_starts_over_and_says_so(tmp_path, monkeypatch, capfd):
    overrides = [*BASE, "env=cartpole"]
    full = tmp_path / "full"
    run_config(overrides, full)
    with monkeypatch.context() as m:
        kill_at_update(m, "ppo", 2)
        with pytest.raises(Killed):
            run_config(overrides, tmp_path / "run")
    capfd.readouterr()
    run_config(["resume=true"], tmp_path / "run")
    assert "no checkpoint yet" in capfd.readouterr().err
    assert_same(outputs(tmp_path / "run"), outputs(full))


def test_the_final_evaluation_is_logged_once(tmp_path):
    run_config([*BASE, "env=cartpole", "eval.every=256"], tmp_path / "run")  # the last batch is due for one anyway
    with open(tmp_path / "run" / "eval.csv") as fh:
        frames = [int(row["frames"]) for row in csv.DictReader(fh)]
    assert frames == [256, 512, 768, 1024]


def test_sigterm_writes_a_checkpoint_and_names_the_run_folder(tmp_path):
    args = [
        "env=cartpole",
        "algo=dqn",
        "train.frames=10000000",
        "checkpoint.every=100000000",
        "eval.every=0",
        "progress=none",
        "hydra.run.dir=run",
    ]
    proc = subprocess.Popen(
        [UNIFIED_RUN, *with_switches(args)],  # resume=true below repeats the suite's switches
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONHASHSEED": "0"},
    )
    updates = tmp_path / "run" / "updates.csv"
    deadline = time.time() + 240
    while (
        time.time() < deadline
        and proc.poll() is None
        and not (updates.exists() and updates.read_text().count("\n") > 3)
    ):
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert len(err.strip().splitlines()) == 1, err
    assert f"resume=true hydra.run.dir={tmp_path / 'run'}" in err
    assert (tmp_path / "run" / "checkpoints" / ckpt.LATEST).is_file()
    resumed = run_cli("resume=true", "train.frames=4096", "hydra.run.dir=run", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr


def test_ctrl_c_ends_the_batch_writes_a_checkpoint_and_the_run_resumes_exactly(tmp_path, monkeypatch, uninterrupted):
    """SIGINT in the middle of a batch: the run finishes that batch, checkpoints, and stops; resumed, it
    writes what the uninterrupted run writes."""
    from unified.common.errors import Interrupted

    overrides = [*BASE, *MAIN["ppo"]]
    cls, update, calls = ALGORITHMS["ppo"].target, ALGORITHMS["ppo"].target.update, [0]

    def interrupted(self, *args, **kwargs):
        calls[0] += 1
        if calls[0] == 6:
            os.kill(os.getpid(), signal.SIGINT)  # arrives while the 6th batch is being learned from
        return update(self, *args, **kwargs)

    before = signal.getsignal(signal.SIGINT)
    with monkeypatch.context() as m:
        m.setattr(cls, "update", interrupted)
        signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal (a test worker may ignore SIGINT)
        try:
            with pytest.raises(Interrupted) as err:
                run_config(overrides, tmp_path / "run")
            assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the run's handler is gone again
        finally:
            signal.signal(signal.SIGINT, before)
    assert err.value.frames == 6 * 64 and f"resume=true hydra.run.dir={tmp_path / 'run'}" in str(err.value)
    assert (tmp_path / "run" / "checkpoints" / "ckpt_000000000384").is_dir()
    run_config(["resume=true"], tmp_path / "run")
    assert_same(outputs(tmp_path / "run"), uninterrupted(tuple(overrides)))
