"""Dict observations end to end: mode=record on env=robotics stores each key (now and next), BC / DAgger / GAIL
train on that dataset, a dataset whose keys or shapes differ from the env's is refused in one line, and a killed
dict run resumes exactly with each key in its replay buffer.

One tiny SAC run on FetchReach (the demonstrator) and one recorded dataset are shared by the module."""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from torchrl.data import Bounded

from unified.common.errors import UserError
from unified.datasets import load_dataset
from unified.loop import checkpoint as ckpt

from conftest import outputs, run_config

pytest.importorskip("gymnasium_robotics", reason="gymnasium-robotics is not installed")

ENV = ["env=robotics", "env.id=FetchReach-v4", "env.max_steps=20", "env.num_envs=2", "progress=none"]
KEYS = {"observation": [10], "desired_goal": [3], "achieved_goal": [3]}  # what FetchReach's dict holds, in order


@pytest.fixture(scope="module")
def goal_demo(tmp_path_factory):
    root = tmp_path_factory.mktemp("goal_imitation")
    train = [*ENV, "algo=sac", "train.frames=64", "algo.learning_starts=32", "algo.batch_size=16", "eval.steps=20"]
    run_config(train, root / "expert")
    recorded = run_config(
        [*ENV, "mode=record", f"checkpoint.load={root / 'expert'}", "record.frames=80"], root / "record"
    )
    return SimpleNamespace(root=root, expert=root / "expert", dataset=Path(recorded["dataset"]))


def test_record_stores_each_key_now_and_next(goal_demo):
    info = json.loads((goal_demo.dataset / "dataset.json").read_text())
    assert {key: d["shape"] for key, d in info["observations"].items()} == KEYS
    demos = load_dataset(goal_demo.dataset)
    for key, shape in KEYS.items():
        for entry in (key, ("next", key)):
            assert demos.data[entry].shape == (80, *shape) and demos.data[entry].dtype == torch.float32
    # a goal is the episode's: the same at every step of one episode of one copy (rows: copy after copy)
    goals, episodes = demos.data["desired_goal"], demos.data["episode"]
    first = episodes == episodes[0]
    assert torch.equal(goals[first], goals[first][:1].expand_as(goals[first]))
    assert not torch.equal(goals[0], goals[-1])  # another copy's episode, another goal
    # the achieved goal is the gripper's position (FetchReach), recorded under its own key
    assert torch.allclose(demos.data["achieved_goal"], demos.data["observation"][:, :3])


@pytest.mark.parametrize(
    "algo",
    [["algo=bc"], ["algo=dagger", "algo.aggregate_every=16"], ["algo=gail", "algo.steps_per_batch=16"]],
    ids=["bc", "dagger", "gail"],
)
def test_imitation_trains_on_a_dict_dataset(goal_demo, tmp_path, algo):
    overrides = [*ENV, *algo, f"algo.dataset={goal_demo.dataset}", "train.frames=64", "eval.steps=20"]
    summary = run_config(overrides, tmp_path / "run")
    assert summary["network"] == "dict"
    with open(tmp_path / "run" / "updates.csv") as fh:
        rows = list(csv.DictReader(fh))
    values = [float(v) for row in rows for k, v in row.items() if k.startswith("loss") and v]
    assert values and all(math.isfinite(v) for v in values)


def test_a_dict_dataset_with_other_keys_or_shapes_is_refused_in_one_line(goal_demo, tmp_path):
    demos = load_dataset(goal_demo.dataset)
    actions = Bounded(-torch.ones(4), torch.ones(4), (4,))  # the dataset's own: only the observations differ
    with pytest.raises(UserError, match=r"desired_goal observations are float32\[3\], this env's are float32\[2\]"):
        demos.check({"observation": (10,), "desired_goal": (2,)}, actions)
    with pytest.raises(UserError, match="holds no observation key 'goal'") as err:
        demos.check({"observation": (10,), "goal": (3,)}, actions)
    assert "\n" not in str(err.value)
    # through a run: PointMaze's goals are 2-d, this dataset's 3-d
    with pytest.raises(UserError, match="algo.dataset=.*its observations are float32\\[10\\], this env's are"):
        run_config(
            ["env=robotics", "algo=bc", f"algo.dataset={goal_demo.dataset}", "train.frames=8", "progress=none"],
            tmp_path / "maze",
        )


def _tampered(goal_demo, tmp_path, edit) -> Path:
    copy = tmp_path / "dataset"
    shutil.copytree(goal_demo.dataset, copy)
    edit(copy)
    return copy


def _drop_next_goal(root: Path) -> None:
    info = json.loads((root / "dataset.json").read_text())
    del info["fields"]["next/desired_goal"]
    (root / "dataset.json").write_text(json.dumps(info))


def _nan_goal(root: Path) -> None:
    goals = np.memmap(root / "data" / "desired_goal.memmap", dtype=np.float32, mode="r+")
    goals[5] = np.nan
    goals.flush()


@pytest.mark.parametrize(
    "edit,message",
    [(_drop_next_goal, "dataset.json is damaged"), (_nan_goal, "desired_goal holds nan or inf observations")],
    ids=["key_missing", "nan_goal"],
)
def test_a_damaged_dict_dataset_is_one_line(goal_demo, tmp_path, edit, message):
    dataset = _tampered(goal_demo, tmp_path, edit)
    with pytest.raises(UserError, match=message) as err:
        run_config([*ENV, "algo=bc", f"algo.dataset={dataset}", "train.frames=8"], tmp_path / "run")
    assert "\n" not in str(err.value) and not (tmp_path / "run" / "config.yaml").exists()


# ---------------------------------------------------------------------------- resume of a dict run
class Killed(BaseException):
    """The process dies here: no handler, no final checkpoint."""


RESUMED = [
    *ENV,
    "algo=sac",
    "algo.learning_starts=32",
    "algo.batch_size=16",
    "algo.steps_per_batch=8",
    "train.frames=192",
    "checkpoint.every=64",
    "checkpoint.every_seconds=null",
    "eval.every=96",
    "eval.steps=20",
    "metrics.window=16",
]


def test_a_killed_dict_run_resumes_exactly_with_each_key_in_its_buffer(tmp_path, monkeypatch):
    from unified.algorithms.sac import SAC

    full = tmp_path / "full"
    run_config(RESUMED, full)
    killed, update, calls = tmp_path / "killed", SAC.update, [0]

    def dying(self, *args, **kwargs):
        calls[0] += 1
        if calls[0] == 7:  # past the checkpoint at 64 frames
            raise Killed
        return update(self, *args, **kwargs)

    with monkeypatch.context() as m:
        m.setattr(SAC, "update", dying)
        with pytest.raises(Killed):
            run_config(RESUMED, killed)
    saved = json.loads((ckpt.find_checkpoint(killed) / ckpt.BUFFERS / "replay" / "buffer.json").read_text())
    stored = {tuple(array["key"]): array["shape"][1:] for array in saved["arrays"]}
    for key, shape in KEYS.items():  # every key of the dict, now and next, in the checkpointed buffer
        assert stored[(key,)] == shape and stored[("next", key)] == shape, key
    run_config(["resume=true"], killed)
    a, b = outputs(killed), outputs(full)
    for key in ("metrics", "eval", "updates", "frames"):
        assert a[key] == b[key], key
    for name, params in a["weights"].items():
        for key, value in params.items():
            assert torch.equal(value, b["weights"][name][key]), (name, key)
