"""Save, load, eval; bad checkpoints; atomic writes; no code runs from a checkpoint file."""

from __future__ import annotations

import pickle

import pytest
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from unified.common.errors import UserError
from unified.loop import checkpoint as ckpt
from unified.loop.experiment import Experiment

from conftest import TINY, compose_config, run_config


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
