"""Save, load, eval; bad checkpoints; atomic writes; no code runs from a checkpoint file."""

from __future__ import annotations

import pickle

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from unified.common.errors import UserError
from unified.loop import checkpoint as ckpt
from unified.loop.experiment import Experiment

from conftest import TINY, compose_config, nan_on_third_ppo_update, run_config


def actions(experiment: Experiment, observations: torch.Tensor) -> torch.Tensor:
    td = experiment.env.reset()
    td.set("observation", observations)
    policy = experiment.algo.collect_policy
    policy.eval()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        return policy(td.clone())["action"]


@pytest.mark.parametrize("algo", ["ppo", "dqn"])
def test_loaded_policy_chooses_the_same_actions(tmp_path, algo):
    run_dir = tmp_path / "run"
    overrides = [f"algo={algo}", "env=cartpole", *TINY]
    run_config(overrides, run_dir)
    trained = Experiment(compose_config(overrides), tmp_path / "a")
    trained.load_weights(str(run_dir), full=True)
    fresh = Experiment(compose_config(overrides), tmp_path / "b")
    fresh.load_weights(str(run_dir), full=False)
    obs = torch.randn(trained.num_envs, 4) * 0.5
    assert torch.equal(actions(trained, obs), actions(fresh, obs))
    untrained = Experiment(compose_config(overrides + ["seed=123"]), tmp_path / "c")
    # the loaded weights are really the trained ones, not a fresh init of the same seed
    assert any(
        not torch.equal(p, q)
        for p, q in zip(untrained.algo.collect_policy.parameters(), fresh.algo.collect_policy.parameters())
    )


def test_eval_mode_runs_the_loaded_policy(tmp_path):
    run_config(["env=cartpole", *TINY], tmp_path / "train")
    summary = run_config(
        ["env=cartpole", "mode=eval", f"checkpoint.load={tmp_path / 'train'}", *TINY], tmp_path / "eval"
    )
    assert summary["eval"]["evaluations"] == 1 and summary["frames"] == 0
    assert summary["eval"]["last_reward"] is not None


def test_checkpoint_from_another_env_or_algo_is_refused(tmp_path):
    run_config(["env=cartpole", *TINY], tmp_path / "run")
    with pytest.raises(UserError, match="algo=ppo"):
        run_config(
            ["env=cartpole", "algo=dqn", "mode=eval", f"checkpoint.load={tmp_path / 'run'}", *TINY], tmp_path / "x"
        )
    with pytest.raises(UserError, match="env"):
        run_config(
            ["env=gym", "env.id=Acrobot-v1", "mode=eval", f"checkpoint.load={tmp_path / 'run'}", *TINY], tmp_path / "y"
        )


def test_missing_and_corrupt_checkpoints_are_user_errors(tmp_path):
    with pytest.raises(UserError, match="no such file"):
        ckpt.find_checkpoint(tmp_path / "nowhere")
    run_config(["env=cartpole", *TINY], tmp_path / "run")
    found = ckpt.find_checkpoint(tmp_path / "run")
    (found / "state.pt").write_bytes(b"not a checkpoint at all")
    with pytest.raises(UserError, match="corrupt"):
        ckpt.read_checkpoint(found)
    (found / "meta.json").write_text("{broken")
    with pytest.raises(UserError, match="unreadable"):
        ckpt.read_checkpoint(found)


class _Exploit:
    def __reduce__(self):
        return (open, ("/tmp/unified-pwned-by-checkpoint", "w"))


def test_loading_never_executes_code_from_the_file(tmp_path):
    import os

    target = "/tmp/unified-pwned-by-checkpoint"
    if os.path.exists(target):
        os.remove(target)
    folder = tmp_path / "ckpt_000000000001"
    folder.mkdir()
    (folder / "meta.json").write_text("{}")
    with open(folder / "state.pt", "wb") as fh:
        pickle.dump({"algorithm": _Exploit()}, fh)
    torch.save({"algorithm": _Exploit()}, folder / "state.pt")
    with pytest.raises(UserError):
        ckpt.read_checkpoint(folder)
    assert not os.path.exists(target)


def test_a_failed_save_leaves_the_previous_checkpoint_whole(tmp_path, monkeypatch):
    run_dir = tmp_path / "run"
    ckpt.save_checkpoint(run_dir, 100, {"env": "e"}, {"x": torch.ones(3)})

    def crash(*args, **kwargs):
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(torch, "save", crash)
    with pytest.raises(OSError):
        ckpt.save_checkpoint(run_dir, 200, {"env": "e"}, {"x": torch.zeros(3)})
    found = ckpt.find_checkpoint(run_dir)
    assert found.name == "ckpt_000000000100"
    meta, state = ckpt.read_checkpoint(found)
    assert meta["frames"] == 100 and torch.equal(state["x"], torch.ones(3))


def test_only_the_newest_checkpoints_are_kept(tmp_path):
    for frames in (1, 2, 3, 4):
        ckpt.save_checkpoint(tmp_path, frames, {}, {"f": frames}, keep=2)
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("ckpt_*")) == [
        "ckpt_000000000003",
        "ckpt_000000000004",
    ]


# ---------------------------------------------------------------------------------------------- what pruning may delete
def _user_folder(path, text="mine"):
    path.mkdir(parents=True)
    (path / "notes.txt").write_text(text)
    return path


def test_pruning_deletes_only_checkpoints_unified_wrote(tmp_path):
    root = tmp_path / "checkpoints"
    mine = [
        _user_folder(root / "ckpt_-mybest"),
        _user_folder(root / "ckpt_1"),  # not the name save_checkpoint writes (12 digits)
        _user_folder(root / "ckpt_000000000002"),  # our name, but no meta.json
    ]
    wrong = _user_folder(root / "ckpt_000000000003")
    (wrong / "meta.json").write_text('{"frames": 7}')  # a meta.json that names other frames
    mine.append(wrong)
    garbled = _user_folder(root / "ckpt_000000000004")
    (garbled / "meta.json").write_text("{not json")
    mine.append(garbled)
    outside = _user_folder(tmp_path / "elsewhere")
    (root / "ckpt_000000000005").symlink_to(outside)  # a link named like ours
    before = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file()}
    for frames in (10, 20, 30):
        ckpt.save_checkpoint(tmp_path, frames, {}, {"f": frames}, keep=1)
    assert all(p.is_dir() for p in mine) and (root / "ckpt_000000000005").is_symlink()
    assert all(p.read_bytes() == data for p, data in before.items())
    assert not (root / "ckpt_000000000010").exists() and not (root / "ckpt_000000000020").exists()
    assert ckpt.find_checkpoint(tmp_path).name == "ckpt_000000000030"


def test_leftovers_removal_removes_only_our_temporary_folders_never_through_a_link(tmp_path):
    ckpt.save_checkpoint(tmp_path, 10, {}, {"f": 10})
    root = tmp_path / "checkpoints"
    (root / ".ckpt_000000000020.tmp4242").mkdir()  # a write a kill interrupted
    (root / ".ckpt_000000000020.tmp4242" / "state.pt").write_bytes(b"half")
    (root / ".latest.tmp4242").write_text("ckpt_000000000020")
    outside = _user_folder(tmp_path / "elsewhere")
    (root / ".ckpt_000000000030.tmp7").symlink_to(outside)
    (root / ".notes.tmp").write_text("mine")
    _user_folder(root / ".backup.tmp1")
    ckpt.remove_leftovers(tmp_path)
    assert sorted(p.name for p in root.iterdir()) == [
        ".backup.tmp1",
        ".ckpt_000000000030.tmp7",
        ".notes.tmp",
        "ckpt_000000000010",
        "latest",
    ]
    assert (outside / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize(
    "link", ["checkpoints", "checkpoints/ckpt_000000000020", "checkpoints/.ckpt_000000000020.tmp{pid}", "latest"]
)
def test_a_link_where_a_checkpoint_is_written_is_refused_in_one_line(tmp_path, link):
    import os

    run = tmp_path / "run"
    if link != "checkpoints":
        ckpt.save_checkpoint(run, 10, {}, {"f": 10})
    outside = _user_folder(tmp_path / "elsewhere")
    path = run / ("checkpoints/latest" if link == "latest" else link.format(pid=os.getpid()))
    if link == "latest":
        path.unlink()
    path.parent.mkdir(parents=True, exist_ok=True)
    path.symlink_to(outside)
    with pytest.raises(UserError) as info:
        ckpt.save_checkpoint(run, 20, {}, {"f": 20})
    assert str(info.value) == (
        f"{path} is a symbolic link where a checkpoint is written; "
        "remove the link (unified writes a run's checkpoints only into real folders), then resume=true"
    )
    assert sorted(p.name for p in outside.iterdir()) == ["notes.txt"] and path.is_symlink()
    if link == "checkpoints":
        with pytest.raises(UserError, match="is a symbolic link"):
            ckpt.remove_leftovers(run)  # resume=true stops there too, before anything is removed


# ---------------------------------------------------------------------------------------------- resumed CSVs, nan runs
def test_a_resumed_run_writes_only_lf_line_endings(tmp_path):
    run = tmp_path / "run"
    run_config(["env=cartpole", *TINY], run)
    run_config(["resume=true", "train.frames=768"], run)  # cut back to the checkpoint's rows, then written on
    csvs = sorted(run.rglob("*.csv"))
    assert {p.name for p in csvs} >= {"metrics.csv", "eval.csv", "updates.csv"}
    for path in csvs:
        data = path.read_bytes()
        assert b"\r" not in data and data.count(b"\n") > 1, path


@pytest.mark.parametrize(
    "every, kept",
    [
        (64, "the last good checkpoint, {run}/checkpoints/ckpt_000000000128, is kept"),
        (10_000, "no checkpoint was written before it stopped"),
    ],
)
def test_a_run_stopped_by_nan_says_which_checkpoint_it_kept(tmp_path, monkeypatch, every, kept):
    from unified.common.errors import NonFiniteError

    nan_on_third_ppo_update(monkeypatch)
    run = tmp_path / "run"
    overrides = ["env=cartpole", "env.num_envs=4", "algo.steps_per_batch=16", "train.frames=256", "eval.every=0"]
    with pytest.raises(NonFiniteError) as info:
        run_config([*overrides, f"checkpoint.every={every}", "metrics.window=16", "progress=none"], run)
    assert str(info.value).endswith(f"then start a new run ({kept.format(run=run)})"), str(info.value)
    assert (run / "checkpoints" / ckpt.LATEST).is_file() == (every == 64)
