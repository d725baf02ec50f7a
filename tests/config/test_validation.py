"""Issue 13: every bad value is one line (exit 2), never a traceback or a silent garbage run.

Ranges declared on the schema dataclasses and checked in one place (unified.config.validation); run
folders that must not be written into; a full disk; training that turns nan / inf (exit 3);
sweeps with a failing trial; paths with spaces, unicode and '='.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import math
import os
from pathlib import Path

import pytest
import torch

from unified.common.errors import DiskFullError, NonFiniteError, UserError
from unified.config.settings import MAX_SEED, RANGE, Config, Range
from unified.config.validation import _numeric, _type_hints, check_run_dir, numeric_fields, validate
from unified.loop import checkpoint as ckpt
from unified.loop.nonfinite import check_finite

from conftest import CONF, compose_config, nan_on_third_ppo_update, run_cli, run_config, run_main

# a run of a few 64-frame batches: 4 envs x 16 steps, a checkpoint after each
SMALL = [
    "env=cartpole",
    "env.num_envs=4",
    "algo.steps_per_batch=16",
    "train.frames=256",
    "checkpoint.every=64",
    "eval.every=0",
    "metrics.window=16",
    "progress=none",
]


def one_line_error(call) -> str:
    with pytest.raises(UserError) as info:
        call()
    message = str(info.value)
    assert "\n" not in message and message.strip() == message, message
    return message


# ---------------------------------------------------------------------------------------------- 1. ranges
BAD_VALUES = [  # (overrides, start of the message); each is refused before any work
    (["algo.lr=nan"], "algo.lr=nan must be a finite number, positive (> 0); pass e.g. algo.lr="),
    (["algo.lr=-0.01"], "algo.lr=-0.01 must be positive (> 0); pass e.g. algo.lr="),
    (["algo.lr=0"], "algo.lr=0.0 must be positive"),
    (["algo.lr=inf"], "algo.lr=inf must be a finite number"),
    (["algo.lr=-inf"], "algo.lr=-inf must be a finite number"),
    (["seed=99999999999999999999"], f"seed=99999999999999999999 must be in [0, {MAX_SEED}]; pass e.g. seed=0"),
    (["seed=-1"], "seed=-1 must be in [0,"),
    ([f"seed={MAX_SEED + 1}"], f"seed={MAX_SEED + 1} must be in"),
    (["train.seconds=nan"], "train.seconds=nan must be a finite number"),
    (["train.seconds=-5"], "train.seconds=-5.0 must be positive"),
    (["train.seconds=inf"], "train.seconds=inf must be a finite number"),
    (["train.frames=0"], "train.frames=0 must be positive"),
    (["train.frames=100000000000000000000"], "train.frames=100000000000000000000 must be at most"),
    (["train.episodes=0"], "train.episodes=0 must be positive"),
    (["train.stop_at_window=nan"], "train.stop_at_window=nan must be a finite number"),
    (["algo=dqn", "algo.batch_size=0"], "algo.batch_size=0 must be positive (> 0); pass e.g. algo.batch_size=128"),
    (["algo=dqn", "algo.buffer_size=-1"], "algo.buffer_size=-1 must be positive"),
    (["algo=dqn", "algo.eps_start=1.5"], "algo.eps_start=1.5 must be in [0, 1]"),
    (["algo=dqn", "algo.eps_end=-0.1"], "algo.eps_end=-0.1 must be in [0, 1]"),
    (["algo=dqn", "algo.dropout=1"], "algo.dropout=1.0 must be in [0, 1)"),
    (["algo=dqn", "algo.tau=1.5"], "algo.tau=1.5 must be in [0, 1]"),
    (["algo=dqn", "algo.learning_starts=-1"], "algo.learning_starts=-1 must be >= 0"),
    (["algo=dqn", "algo.target_update_interval=0"], "algo.target_update_interval=0 must be positive"),
    (["algo=dqn", "algo.updates_per_batch=0"], "algo.updates_per_batch=0 must be positive"),
    (["algo.gamma=1.5"], "algo.gamma=1.5 must be in [0, 1]; pass e.g. algo.gamma=0.99"),
    (["algo.gamma=-0.1"], "algo.gamma=-0.1 must be in [0, 1]"),
    (["algo.lmbda=2"], "algo.lmbda=2.0 must be in [0, 1]"),
    (["algo.clip_epsilon=0"], "algo.clip_epsilon=0.0 must be positive"),
    (["algo.entropy_coeff=-0.01"], "algo.entropy_coeff=-0.01 must be >= 0"),
    (["algo.critic_coeff=nan"], "algo.critic_coeff=nan must be a finite number"),
    (["algo.max_grad_norm=-1"], "algo.max_grad_norm=-1.0 must be >= 0"),
    (["algo.epochs=0"], "algo.epochs=0 must be positive"),
    (["algo.minibatches=0"], "algo.minibatches=0 must be positive"),
    (["algo.steps_per_batch=0"], "algo.steps_per_batch=0 must be positive"),
    (["algo=a2c", "algo.buffer_size=0"], "algo.buffer_size=0 must be positive"),
    (["algo=reinforce", "algo.bptt_steps=-1"], "algo.bptt_steps=-1 must be >= 0"),
    (["algo=reinforce", "algo.entropy_anneal_frames=-5"], "algo.entropy_anneal_frames=-5 must be >= 0"),
    (["algo=bc", "algo.batch_size=0"], "algo.batch_size=0 must be positive"),
    (["algo=dagger", "algo.beta=2"], "algo.beta=2.0 must be in [0, 1]"),
    (["algo=dagger", "algo.epochs=0"], "algo.epochs=0.0 must be positive"),
    (["algo=gail", "algo.disc_hidden=[0]"], "algo.disc_hidden=[0]: each value must be in [1, 65536]"),
    (["algo=gail", "algo.bc_lr=-1"], "algo.bc_lr=-1.0 must be positive"),
    (["algo=sac", "env=pendulum", "algo.tau=0"], "algo.tau=0.0 must be in (0, 1]"),
    (["algo=sac", "env=pendulum", "algo.alpha_init=0"], "algo.alpha_init=0.0 must be positive"),
    (["algo=sac", "env=pendulum", "algo.critic_lr=nan"], "algo.critic_lr=nan must be a finite number"),
    (["algo=td3", "env=pendulum", "algo.policy_delay=0"], "algo.policy_delay=0 must be positive"),
    (["algo=td3", "env=pendulum", "algo.noise_clip=-0.5"], "algo.noise_clip=-0.5 must be >= 0"),
    (["algo=ddpg", "env=pendulum", "algo.ou_dt=0"], "algo.ou_dt=0.0 must be positive"),
    (["algo=ddpg", "env=pendulum", "algo.critic_weight_decay=-1"], "algo.critic_weight_decay=-1.0 must be >= 0"),
    (
        ["network.hidden=[64,0]"],
        "network.hidden=[64,0]: each value must be in [1, 65536]; pass e.g. network.hidden=[64,64]",
    ),
    (["network.hidden=[64,1000000]"], "network.hidden=[64,1000000]: each value must be in [1, 65536]"),
    (["network=cnn", "network.downsample=0"], "network.downsample=0 must be in [1, 1024]"),
    (["network=lstm", "network.hidden_size=0"], "network.hidden_size=0 must be in [1, 65536]"),
    (["network=lstm", "network.num_layers=0"], "network.num_layers=0 must be in [1, 64]"),
    (["env.num_envs=0"], "env.num_envs=0 must be in [1, 65536]; pass e.g. env.num_envs="),
    (["env.num_envs=1000000"], "env.num_envs=1000000 must be in [1, 65536]"),
    (["env.eval_num_envs=0"], "env.eval_num_envs=0 must be in [1, 65536]"),
    (["env.frame_stack=0"], "env.frame_stack=0 must be in [1, 1024]"),
    (["env.max_steps=0"], "env.max_steps=0 must be positive"),
    (["env.end_penalty=nan"], "env.end_penalty=nan must be a finite number; pass e.g. env.end_penalty=0.0"),
    (["env=catch", "env.size=0"], "env.size=0 must be in [1, 8192]"),
    (["env=catch", "env.end_score=-1"], "env.end_score=-1 must be positive"),
    (["env=driving", "env.dt=0"], "env.dt=0.0 must be positive"),
    (["env=driving", "env.collision_weight=-1"], "env.collision_weight=-1.0 must be >= 0"),
    (["env=driving", "env.goal_reward=inf"], "env.goal_reward=inf must be a finite number"),
    (["env=ballbalance", "env.max_tilt=-1"], "env.max_tilt=-1.0 must be positive"),
    (["env=ballbalance", "env.frame_skip=0"], "env.frame_skip=0 must be in [1, 10000]"),
    (["env=gym", "env.image_size=0"], "env.image_size=0 must be in [1, 8192]"),
    (["env=dmc", "env.action_repeat=0"], "env.action_repeat=0 must be in [1, 10000]"),
    (["eval.every=-1"], "eval.every=-1 must be >= 0"),
    (["eval.steps=0"], "eval.steps=0 must be positive"),
    (["checkpoint.every=0"], "checkpoint.every=0 must be positive"),
    (["checkpoint.keep=0"], "checkpoint.keep=0 must be positive"),
    (["checkpoint.every_seconds=nan"], "checkpoint.every_seconds=nan must be a finite number"),
    (["checkpoint.every_seconds=-1"], "checkpoint.every_seconds=-1.0 must be positive"),
    (["record.frames=0"], "record.frames=0 must be positive"),
    (["metrics.window=0"], "metrics.window=0 must be positive"),
    (
        ["metrics.target_return=nan"],
        "metrics.target_return=nan must be a finite number; pass e.g. metrics.target_return=475",
    ),
    (["metrics.target_episodes=0"], "metrics.target_episodes=0 must be positive"),
    (["logger.replay_every=-1"], "logger.replay_every=-1 must be >= 0"),
    (["threads=0"], "threads=0 must be in [1, 1024]"),
    (["threads=100000"], "threads=100000 must be in [1, 1024]"),
]
CROSS_FIELD = [  # kept from experiment.validate: values that are fine alone, not together
    (["train.stop_at_target=train"], "needs a target: pass metrics.target_return"),
    (["train.stop_at_target=eval", "metrics.target_return=475", "eval.every=0"], "needs evaluations"),
    (["logger.replay_every=64"], "needs logger=rerun"),
    (["mode=eval"], "mode=eval needs a policy"),
    (["mode=record"], "mode=record needs a trained policy"),
    (["mode=record", "checkpoint.load=somewhere", "resume=true"], "drop resume=true"),
]


@pytest.mark.parametrize(
    "overrides,expected", BAD_VALUES + CROSS_FIELD, ids=[" ".join(o) for o, _ in BAD_VALUES + CROSS_FIELD]
)
def test_a_bad_value_is_refused_in_one_line_naming_it_and_a_fix(overrides, expected):
    message = one_line_error(lambda: validate(compose_config(overrides)))
    assert message.startswith(expected) or expected in message, message


GOOD_EDGES = [
    ["algo.gamma=0"],
    ["algo.gamma=1"],
    ["algo=dqn", "algo.tau=0"],
    ["algo=dqn", "algo.tau=1"],
    ["seed=0"],
    [f"seed={MAX_SEED}"],
    ["eval.every=0"],
    ["algo.max_grad_norm=0"],
    ["algo=sac", "env=pendulum", "algo.tau=1"],
    ["env.max_steps=null"],
    ["algo.lr=1e30"],
    ["metrics.target_return=-1e9"],
    ["env.end_penalty=-50"],
    ["network.hidden=[]"],
]


@pytest.mark.parametrize("overrides", GOOD_EDGES, ids=[" ".join(o) for o in GOOD_EDGES])
def test_values_at_the_edges_of_their_ranges_are_accepted(overrides):
    validate(compose_config(overrides))


def _schema_classes() -> list[type]:
    from unified.algorithms import ALGORITHMS
    from unified.envs import ENVS
    from unified.networks import NETWORKS

    classes, todo = [], [Config, *(e.config for registry in (ENVS, ALGORITHMS, NETWORKS) for e in registry.entries())]
    while todo:
        cls = todo.pop()
        classes.append(cls)
        todo += [
            h
            for h in _type_hints(cls).values()
            if isinstance(h, type) and dataclasses.is_dataclass(h) and h not in classes
        ]
    return classes


def test_every_numeric_field_of_every_schema_declares_its_range_and_its_default_is_in_it():
    checked = 0
    for cls in _schema_classes():
        hints = _type_hints(cls)
        for f in dataclasses.fields(cls):
            numeric = _numeric(hints[f.name])
            if numeric is None:
                continue
            assert RANGE in f.metadata, (
                f"{cls.__name__}.{f.name}: declare its range (unified.config.settings positive / at_least / ...)"
            )
            rng: Range = f.metadata[RANGE]
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            for value in default if isinstance(default, list) else [default]:
                if value is not None:
                    assert value in rng, f"{cls.__name__}.{f.name}={value} is outside its own range {rng.describe()}"
            if default is None:
                example = rng.example
                assert example is not None, f"{cls.__name__}.{f.name}: an Optional field needs an example"
                assert all(v in rng for v in (example if isinstance(example, list) else [example])), (
                    f"{cls.__name__}.{f.name}"
                )
            checked += 1
    assert checked > 150  # every algorithm, env and network field, and the top-level ones


def test_every_option_and_preset_is_within_its_ranges():
    for group in ("env", "algo", "network"):
        for option in sorted(p.stem for p in (Path(CONF) / group).glob("*.yaml")):
            validate(compose_config([f"{group}={option}"]))
    for preset in sorted(p.stem for p in (Path(CONF) / "experiment").glob("*.yaml")):
        validate(compose_config([f"experiment={preset}"]))


def test_the_walk_reaches_the_chosen_options_fields():
    keys = {f.key for f in numeric_fields(compose_config(["algo=sac", "env=driving", "network=lstm"]))}
    assert {
        "algo.alpha_lr",
        "algo.tau",
        "env.collision_weight",
        "env.num_envs",
        "network.hidden_size",
        "network.hidden",
        "train.frames",
        "seed",
        "checkpoint.every_seconds",
    } <= keys
    assert "algo.epochs" not in keys  # PPO's field, not SAC's


# ---------------------------------------------------------------------------------------------- 2. run folders
def test_run_folders_that_must_not_be_written_into(tmp_path):
    assert "filesystem root" in one_line_error(lambda: check_run_dir(Path("/")))
    (tmp_path / "file.txt").write_text("x")
    assert "is a file" in one_line_error(lambda: check_run_dir(tmp_path / "file.txt"))
    other = tmp_path / "project"
    other.mkdir()
    (other / "notes.md").write_text("mine")
    assert "already holds other files (notes.md" in one_line_error(lambda: check_run_dir(other))
    (other / "config.yaml").write_text("lr: 0.1\n")  # a config.yaml, but not one unified wrote
    assert "no unified run" in one_line_error(lambda: check_run_dir(other))
    # fine: a new folder, an empty one, one with only Hydra's own output, a run of unified's
    check_run_dir(tmp_path / "new" / "run")
    (tmp_path / "empty").mkdir()
    check_run_dir(tmp_path / "empty")
    (tmp_path / "hydra_only" / ".hydra").mkdir(parents=True)
    check_run_dir(tmp_path / "hydra_only")
    run_config(SMALL, tmp_path / "run")
    check_run_dir(tmp_path / "run")


def test_a_run_never_writes_into_a_folder_of_other_files(tmp_path):
    other = tmp_path / "project"
    other.mkdir()
    (other / "data.csv").write_text("1,2\n")
    assert "already holds other files" in one_line_error(lambda: run_config(SMALL, other))
    assert sorted(p.name for p in other.iterdir()) == ["data.csv"]


# ---------------------------------------------------------------------------------------------- 3. full disk
class FullDisk:
    """A text file on a disk with `room` bytes left: writes past it write what fits, then raise ENOSPC."""

    def __init__(self, fh, room: list[int]):
        self.fh, self.room = fh, room

    def write(self, text: str) -> int:
        fits = max(0, self.room[0])
        self.fh.write(text[:fits])
        self.fh.flush()
        self.room[0] -= len(text)
        if self.room[0] < 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        return len(text)

    def __getattr__(self, name):
        return getattr(self.fh, name)

    def __iter__(self):
        return iter(self.fh)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.fh.close()


def test_csv_files_keep_their_header_and_whole_rows_on_a_full_disk(tmp_path, monkeypatch):
    from unified.loggers import csv as csv_logger

    room = [10**9]
    monkeypatch.setattr(csv_logger, "open", lambda *a, **k: FullDisk(open(*a, **k), room), raising=False)
    logger = csv_logger.CSVLogger(tmp_path)
    logger.log_scalars(64, 0.1, {"loss": 0.5})
    logger.log_scalars(128, 0.2, {"loss": 0.4})
    before = (tmp_path / "updates.csv").read_text()
    room[0] = 5  # the next row does not fit: part of it reaches the file, then ENOSPC
    message = one_line_error(lambda: logger.log_scalars(192, 0.3, {"loss": 0.3}))
    assert isinstance(DiskFullError(message), UserError)
    assert message == (f"disk full while writing {tmp_path / 'updates.csv'}; free space, then run the command again")
    assert (tmp_path / "updates.csv").read_text() == before  # the header and both rows, no half row
    # a new column rewrites the file through a temporary one: a full disk leaves the old file whole
    (tmp_path / "b").mkdir()
    room[0] = 10**9
    logger2 = csv_logger.CSVLogger(tmp_path / "b")
    logger2.log_scalars(64, 0.1, {"loss": 0.5})
    before = (tmp_path / "b" / "updates.csv").read_text()
    room[0] = 3
    one_line_error(lambda: logger2.log_scalars(128, 0.2, {"loss": 0.4, "entropy": 0.7}))
    assert (tmp_path / "b" / "updates.csv").read_text() == before
    assert not list((tmp_path / "b").glob(".*.tmp"))
    # a rewind (resume) too
    room[0] = 0
    one_line_error(lambda: logger.rewind({"updates": 1}))
    assert (tmp_path / "updates.csv").read_text().startswith("frames,seconds,loss\n")
    for name in ("metrics.csv", "eval.csv"):
        assert (tmp_path / name).read_text().startswith("window,frames,seconds,reward")


def test_a_full_disk_while_checkpointing_keeps_the_last_whole_checkpoint(tmp_path, monkeypatch):
    saves, real_save = [], torch.save

    def save(obj, f, *args, **kwargs):
        saves.append(f)
        if len(saves) == 3:
            if hasattr(f, "write"):
                f.write(b"partial")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_save(obj, f, *args, **kwargs)

    monkeypatch.setattr(torch, "save", save)
    run = tmp_path / "run"
    message = one_line_error(lambda: run_config(SMALL, run))
    assert message.startswith("disk full while writing") and message.endswith(
        f"free space, then continue with resume=true hydra.run.dir={run}"
    )
    root = run / "checkpoints"
    assert (root / ckpt.LATEST).read_text() == "ckpt_000000000128"  # the second one: the third failed
    assert not list(root.glob(".*")), "a half-written checkpoint was left behind"
    meta, state = ckpt.read_checkpoint(root / "ckpt_000000000128")
    assert meta["frames"] == 128 and "algorithm" in state
    assert (run / "updates.csv").read_text().startswith("frames,seconds,")
    monkeypatch.setattr(torch, "save", real_save)  # space freed: the run continues from that checkpoint
    summary = run_config([*SMALL, "resume=true"], run)
    assert summary["frames"] == 256


def test_a_full_disk_while_writing_the_summary_or_the_config(tmp_path, monkeypatch):
    real_write_text = Path.write_text

    def write_text(self, *args, **kwargs):
        if self.name in full:
            real_write_text(self, "part")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write_text(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", write_text)
    full = {".summary.json.tmp"}
    message = one_line_error(lambda: run_config(SMALL, tmp_path / "a"))
    assert message.endswith(f"resume=true hydra.run.dir={tmp_path / 'a'}")
    assert not (tmp_path / "a" / "summary.json").exists() and not list((tmp_path / "a").glob(".*.tmp*"))
    full = {".config.yaml.tmp"}
    message = one_line_error(lambda: run_config(SMALL, tmp_path / "b"))
    assert message.endswith("free space, then run the command again")  # no config.yaml: nothing to resume
    assert not (tmp_path / "b").exists()  # nothing written: not even the folder (its lock made it, and removed it)


# ---------------------------------------------------------------------------------------------- 4. nan / inf
def test_check_finite():
    layer = torch.nn.Linear(2, 2)
    check_finite({"loss": 0.5, "fps": 1e6, "flag": True}, {"actor": layer}, 64)
    check_finite(
        {"loss_actor": math.nan, "grad_norm": math.nan}, {"actor": layer}, 64
    )  # nan alone: an update that learned nothing
    with pytest.raises(NonFiniteError, match="grad_norm became inf at frame 64"):
        check_finite({"grad_norm": torch.tensor(math.inf)}, {}, 64)
    with torch.no_grad():
        layer.weight[0, 1] = math.inf
    with pytest.raises(NonFiniteError, match="a parameter of critic became inf at frame 64") as info:
        check_finite({"loss": 0.5}, {"critic": layer}, 64)
    assert info.value.exit_code == 3 and isinstance(info.value, UserError)
    with torch.no_grad():
        layer.weight[1, 1] = math.nan
    with pytest.raises(NonFiniteError, match="a parameter of critic became nan"):
        check_finite({"loss": 0.5}, {"critic": layer}, 64)
    with pytest.raises(
        NonFiniteError, match=r"^loss_critic became nan at frame 1536; lower algo.lr"
    ):  # the loss that did it
        check_finite({"loss_actor": 0.1, "loss_critic": math.nan}, {"critic": layer}, 1536)


def test_training_that_turns_nan_stops_within_one_update_and_keeps_the_last_good_checkpoint(tmp_path, monkeypatch):
    updates = nan_on_third_ppo_update(monkeypatch)
    run = tmp_path / "run"
    with pytest.raises(NonFiniteError) as info:
        run_config(SMALL, run)
    assert str(info.value).startswith("loss_critic became nan at frame 192; lower algo.lr")
    assert len(updates) == 3  # stopped at once
    root = run / "checkpoints"
    assert (root / ckpt.LATEST).read_text() == "ckpt_000000000128"
    assert sorted(p.name for p in root.glob("ckpt_*"))[-1] == "ckpt_000000000128"  # nothing of the bad state
    assert not (run / "summary.json").exists()
    ckpt.read_checkpoint(root / "ckpt_000000000128")


def test_a_nan_parameter_stops_the_run_even_when_the_loss_looked_fine(tmp_path, monkeypatch):
    from unified.algorithms.dqn import DQN

    monkeypatch.setattr(DQN, "update", _poison_after(DQN.update))
    overrides = [*SMALL, "algo=dqn", "algo.learning_starts=64", "algo.batch_size=32"]
    with pytest.raises(NonFiniteError, match=r"^a parameter of \w+ became nan at frame 128; "):
        run_config(overrides, tmp_path / "run")
    assert (tmp_path / "run" / "checkpoints" / ckpt.LATEST).read_text() == "ckpt_000000000064"


def _poison_after(real_update):
    """An update that learns; at the second update that learned it then sets one parameter of the
    algorithm's first module to nan (the losses it logs are still the finite ones computed before)."""
    learned = [0]

    def update(self, batch, replay_buffer=None):
        scalars = real_update(self, batch, replay_buffer)
        if any(key.startswith("loss") for key in scalars):
            learned[0] += 1
            if learned[0] == 2:
                module = next(iter(self.modules().values()))
                with torch.no_grad():
                    next(module.parameters()).view(-1)[0] = math.nan
        return scalars

    return update


# ---------------------------------------------------------------------------------------------- through the CLI
def stderr_line(result) -> str:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert lines[0].startswith("unified-run: error: "), lines[0]
    return lines[0]


CLI_BAD = [
    (["algo.lr=-0.01"], "algo.lr=-0.01 must be positive (> 0); pass e.g. algo.lr="),
    (["algo.lr=nan"], "algo.lr=nan must be a finite number"),
    (["seed=99999999999999999999"], "seed=99999999999999999999 must be in [0, 4294967295]"),
    (["seed=1e30"], "seed=1e30"),  # not an integer: OmegaConf's type check, in one line
    (["train.seconds=nan"], "train.seconds=nan must be a finite number"),
    (["algo=dqn", "algo.batch_size=0"], "algo.batch_size=0 must be positive"),
    (["hydra.run.dir=/"], "hydra.run.dir=/ is the filesystem root"),
    (["env=gym", "env.id=NoSuchEnv-v0"], "NoSuchEnv"),  # found after Hydra made the folder: removed again, parents too
]


@pytest.mark.parametrize("args,expected", CLI_BAD, ids=[" ".join(a) for a, _ in CLI_BAD])
def test_cli_bad_value_is_one_line_exit_2_and_leaves_no_folder(tmp_path, args, expected):
    # the first in a process of its own; the rest through the same main() in this one (no start-up)
    result = (run_cli if args == CLI_BAD[0][0] else run_main)(*args, "train.frames=64", "progress=none", cwd=tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr)
    assert expected in stderr_line(result)
    assert not list(tmp_path.iterdir()), "a refused command left a folder"  # not even outputs/DATE/


def test_cli_refuses_a_folder_of_other_files_and_leaves_it_alone(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("x")
    result = run_main("hydra.run.dir=mine", *SMALL, cwd=tmp_path)
    assert result.returncode == 2 and "already holds other files (thesis.tex" in stderr_line(result)
    assert [p.name for p in (tmp_path / "mine").iterdir()] == ["thesis.tex"]


def test_cli_refuses_a_sweep_folder_of_other_files(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("x")
    result = run_main("-m", "hydra.sweep.dir=mine", "seed=0,1", *SMALL, cwd=tmp_path)
    assert result.returncode == 2 and "already holds other files (thesis.tex, ...) and no unified sweep" in stderr_line(
        result
    )
    assert [p.name for p in (tmp_path / "mine").iterdir()] == ["thesis.tex"]


def test_cli_nan_training_exits_3_in_one_line(tmp_path):
    result = run_main("algo.lr=1e30", *SMALL, "hydra.run.dir=run", cwd=tmp_path)
    assert result.returncode == 3, (result.stdout, result.stderr)
    line = stderr_line(result)
    assert "became nan at frame" in line or "became inf at frame" in line
    assert (tmp_path / "run" / "config.yaml").is_file() and not (tmp_path / "run" / "summary.json").exists()


def test_cli_sweep_a_failing_trial_is_one_line_and_the_others_finish(tmp_path):
    result = run_cli("-m", "algo.lr=0.001,-1", *SMALL, "train.frames=64", cwd=tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr)
    line = stderr_line(result)
    assert "trial #1" in line and "algo.lr=-1.0 must be positive" in line
    summaries = list(tmp_path.rglob("summary.json"))
    assert len(summaries) == 1 and "algo.lr=0.001" in str(summaries[0])
    empty = [d for d, dirs, files in os.walk(tmp_path) if not dirs and not files]
    assert not empty, f"empty folders left: {empty}"
    # every trial refused: not even the sweep's folder stays
    (tmp_path / "all").mkdir()
    result = run_cli("-m", "algo.lr=-1,nan", *SMALL, "train.frames=64", cwd=tmp_path / "all")
    assert result.returncode == 2
    assert len([line for line in result.stderr.splitlines() if line.strip()]) == 2, result.stderr
    assert not list((tmp_path / "all").iterdir())


PATH_ERRORS = [
    (
        ["hydra.run.dir=out/a=b"],
        """quote a value that holds spaces, '=', ',', brackets or non-ASCII letters: 'hydra.run.dir="out/a=b"'""",
    ),
    (["hydra.run.dir=my", "runs/x"], "cannot read 'runs/x' as KEY=VALUE"),  # what an unquoted space in the shell gives
    (["hydra.run.dir=résultats/ü"], """'hydra.run.dir="résultats/ü"'"""),
    (["hydra.run.dir=out/a,b"], """'hydra.run.dir="out/a,b"'"""),
]


@pytest.mark.parametrize("args,expected", PATH_ERRORS, ids=[" ".join(a) for a, _ in PATH_ERRORS])
def test_cli_an_unparsable_path_says_how_to_quote_it(tmp_path, args, expected):
    result = run_main(*args, "train.frames=64", cwd=tmp_path)
    assert result.returncode == 2
    assert expected in stderr_line(result)
    assert not list(tmp_path.iterdir())


def test_cli_quoted_paths_with_spaces_unicode_and_equals_work(tmp_path):
    result = run_main('hydra.run.dir="my runs/résultats ü/lr=0.1"', *SMALL, "train.frames=64", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    run = tmp_path / "my runs" / "résultats ü" / "lr=0.1"
    assert json.loads((run / "summary.json").read_text())["frames"] == 64
    assert f"run folder: {run}" in result.stdout


# ---------------------------------------------------------------------------------------------- issue 24: one line
SECRET = "s3cr3t-token-" + "x" * 80  # what an environment variable an interpolation reads may hold


def test_cli_an_oc_env_interpolation_that_is_no_number_is_one_line_without_its_value(tmp_path):
    # the issue's command, in a process of its own: PATH is not a number, and the line never prints it
    result = run_cli(*SMALL, "algo.lr=${oc.env:PATH}", "hydra.run.dir=runs/x", cwd=tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr)
    line = stderr_line(result)
    assert "algo.lr=${oc.env:PATH}" in line and "must be a number" in line, line
    assert os.environ["PATH"] not in result.stderr + result.stdout
    assert not list(tmp_path.iterdir()), "a refused command left a folder"


@pytest.mark.parametrize(
    "override,expected",
    [
        (
            "algo.lr=${oc.env:UNIFIED_TEST_SECRET}",
            "algo.lr=${oc.env:UNIFIED_TEST_SECRET} gives a str, but algo.lr must",
        ),
        ("algo=dqn", ""),  # the secret in a string field: composes and runs (a legitimate Hydra feature)
        ("algo.gamma=${oc.env:UNIFIED_TEST_NUMBER}", "algo.gamma=${oc.env:UNIFIED_TEST_NUMBER} must be in [0, 1]"),
        ("network.hidden=[${oc.env:UNIFIED_TEST_NUMBER}]", "network.hidden=[${oc.env:UNIFIED_TEST_NUMBER}]: each"),
        ("mode=${oc.env:UNIFIED_TEST_SECRET}", "mode=${oc.env:UNIFIED_TEST_SECRET} gives"),
        ("algo.lr=${oc.env:UNIFIED_TEST_UNSET}", "Environment variable 'UNIFIED_TEST_UNSET' not found"),
        ("algo.lr=${nokey}", "algo.lr=${nokey} cannot be resolved (Interpolation key 'nokey' not found)"),
        ("env.num_envs=${algo.lr}", "env.num_envs=${algo.lr} gives a float, but env.num_envs must be an integer"),
    ],
)
def test_an_interpolation_is_named_as_given_and_its_value_never_shown(override, expected, monkeypatch):
    monkeypatch.setenv("UNIFIED_TEST_SECRET", SECRET)
    monkeypatch.setenv("UNIFIED_TEST_NUMBER", "918273645")  # out of every range it is put in
    if not expected:
        validate(compose_config([override, "env=gym", "env.id=${oc.env:UNIFIED_TEST_SECRET}"]))
        return
    message = one_line_error(lambda: validate(compose_config([override])))
    assert expected in message, message
    assert SECRET[:10] not in message and "918273645" not in message, message


UNKNOWN_KEYS = [
    ("+algo.newkey=1", "algo.newkey is not one of the fields of algo=ppo; they are name, lr, gamma"),
    ("+algo.lrr=1", "did you mean algo.lr?"),
    ("++env.nokey=1", "env.nokey is not one of the fields of env=cartpole"),
    ("+train.newkey=1", "train.newkey is not one of the train keys; they are frames, seconds"),
    ("+newtop=1", "newtop is not one of the config's top-level keys"),
    ("~algo", "algo is not set (did ~algo remove it?)"),
    ("algo.name=dqn", "algo.name=dqn does not fit the PPOConfig fields"),
    ("env.adapter=nope", "env.adapter=nope names no registered env (atari, ballbalance, bitflip, cartpole"),
]


@pytest.mark.parametrize("override,expected", UNKNOWN_KEYS, ids=[o for o, _ in UNKNOWN_KEYS])
def test_a_key_the_schema_does_not_have_is_one_line_naming_it(override, expected):
    message = one_line_error(lambda: validate(compose_config([override])))
    assert expected in message, message


def test_a_long_value_is_cut_in_the_line():
    message = one_line_error(lambda: validate(compose_config(["network.hidden=[" + ",".join(["0"] * 200) + "]"])))
    assert message.startswith("network.hidden=[0,0,") and "...: each value must be in [1, 65536]" in message
    assert len(message) < 200, message


CLI_ONE_LINE = [  # the issue's cases (T = a tiny cartpole run), each one line, exit 2, no folder
    (["+algo.newkey=1"], "algo.newkey is not one of the fields of algo=ppo; they are name, lr,"),
    (["algo.lr=0.1\n2"], r"cannot read the override 'algo.lr=0.1\n2': it holds a line break"),
    (["env.id=Cart\rPole"], r"cannot read the override 'env.id=Cart\rPole'"),
    (["algo=null"], "Config group override must be a string or a list"),
    (["hydra.run.dir=" + "d" * 300 + "/a=b"], "cannot read the override 'hydra.run.dir=ddddddd"),
]


@pytest.mark.parametrize("args,expected", CLI_ONE_LINE, ids=["newkey", "newline", "return", "null group", "long"])
def test_cli_the_issues_cases_are_one_line_exit_2_and_leave_no_folder(tmp_path, args, expected):
    result = run_main(*SMALL, *args, "hydra.run.dir=runs/x", cwd=tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr)
    line = stderr_line(result)
    assert expected in line, line
    assert len(line) < 400, line  # the 300-character folder name is cut
    assert not list(tmp_path.iterdir()), "a refused command left a folder"
