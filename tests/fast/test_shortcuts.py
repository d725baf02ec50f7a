"""unified.fast.shortcuts: from_any hands a tensor back unchanged, as tensordict's own does, and a run
through `unified-run` with fast=true then never imports pandas (fast=false: tensordict's own path does)."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from unified.fast import shortcuts as tensordict_shortcuts

from conftest import run_cli_imports


@pytest.fixture
def shortcut():
    tensordict_shortcuts.return_tensors_at_once()
    yield
    tensordict_shortcuts.restore()


def test_from_any_gives_what_tensordicts_own_gives(shortcut):
    t = torch.arange(6.0).reshape(2, 3)
    assert TensorDict.from_any(t) is t
    nested = {"a": torch.zeros(2, 3), "b": {"c": torch.ones(2)}}
    with_shortcut = TensorDict.from_dict(nested, batch_size=[2])
    tensordict_shortcuts.restore()
    stock = TensorDict.from_dict(nested, batch_size=[2])
    assert TensorDict.from_any(t) is t
    assert (with_shortcut == stock).all() and with_shortcut.batch_size == stock.batch_size
    assert set(with_shortcut.keys(True, True)) == set(stock.keys(True, True))


@pytest.mark.parametrize("fast", ["true", "false"])
def test_a_run_imports_pandas_only_on_tensordicts_own_path(tmp_path, fast):
    args = [
        "env=cartpole",
        "env.num_envs=2",
        "algo.steps_per_batch=16",
        "train.frames=32",
        "eval.every=0",
        "progress=none",
        f"fast={fast}",
    ]
    result, imported = run_cli_imports(*args, cwd=tmp_path, watched=("pandas",))
    assert "| cartpole | ppo |" in result.stdout, result.stderr
    assert imported == (set() if fast == "true" else {"pandas"})
