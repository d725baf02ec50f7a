"""Issue 25: `unified-export` writes a run's greedy policy as a file that runs without unified, torchrl or tensordict.

Each export is loaded in a fresh interpreter where importing unified, torchrl and tensordict fails (and, for ONNX,
torch too), and its actions on 200 observations recorded from the env must be mode=eval's (the real TorchRL policy
under ExplorationType.DETERMINISTIC, computed here): discrete equal, continuous within 1e-5. Runs: DQN on CartPole
(MLP), SAC on Pendulum (continuous), DQN on Catch with network=cnn, and SAC and PPO on FetchReach (env=robotics:
dict observations, network=dict, one named input per key); a hand-built two-key TensorDictModule policy too.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import QValueModule

from unified import export
from unified.common.errors import UserError

from conftest import TINY, run_config

HAS_ONNXRUNTIME = importlib.util.find_spec("onnxruntime") is not None and importlib.util.find_spec("onnx") is not None
needs_onnxruntime = pytest.mark.skipif(not HAS_ONNXRUNTIME, reason="onnx/onnxruntime not installed (unified[export])")
RUNS = {
    "mlp": ["env=cartpole", "algo=dqn"],
    "continuous": ["env=pendulum", "algo=sac"],
    "cnn": ["env=catch", "algo=dqn", "network=cnn"],
}
SHORT = [*TINY, "train.frames=256", "eval.every=256", "checkpoint.every=256"]
OBSERVATIONS = 200

# run in a fresh interpreter: the export alone, with unified, torchrl and tensordict (and for onnx torch) unimportable
RUNNER = """
import json, sys
fmt, jobs = sys.argv[1], json.loads(sys.argv[2])
blocked = ["unified", "torchrl", "tensordict"] + (["torch"] if fmt == "onnx" else [])
for name in blocked:
    sys.modules[name] = None
for name in blocked:
    try:
        __import__(name)
    except ImportError:
        pass
    else:
        raise SystemExit(f"{name} was importable")
import numpy as np
for job in jobs:
    inputs = {name: np.load(path) for name, path in job["inputs"].items()}
    if fmt == "torchscript":
        import torch
        extra = {"unified.json": ""}
        policy = torch.jit.load(job["file"], _extra_files=extra)
        with torch.no_grad():
            action = policy(**{k: torch.from_numpy(v) for k, v in inputs.items()}).numpy()
        meta = json.loads(extra["unified.json"])
    else:
        import onnxruntime
        session = onnxruntime.InferenceSession(job["file"], providers=["CPUExecutionProvider"])
        assert [i.name for i in session.get_inputs()] == list(inputs), [i.name for i in session.get_inputs()]
        (action,) = session.run(["action"], inputs)
        meta = json.loads(session.get_modelmeta().custom_metadata_map["unified.json"])
    np.save(job["action"], action)
    print(json.dumps({"file": job["file"], "meta": meta}))
print("imported:", ",".join(m for m in ("unified", "torchrl", "tensordict", "torch") if sys.modules.get(m)))
"""


def run_exports(fmt: str, jobs: list[dict]) -> dict[str, dict]:
    """Runs every job's export on its inputs in one fresh interpreter; returns each file's metadata."""
    result = subprocess.run(
        [sys.executable, "-I", "-c", RUNNER, fmt, json.dumps(jobs)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr[-3000:]
    lines = result.stdout.strip().splitlines()
    imported = lines[-1].removeprefix("imported:").strip().split(",")
    assert not {"unified", "torchrl", "tensordict"} & set(imported), imported
    assert fmt == "torchscript" or "torch" not in imported, imported
    return {doc["file"]: doc["meta"] for doc in map(json.loads, lines[:-1])}


def recorded(run: Path, scratch: Path, keys=("observation",)):
    """200 observations of the run's eval env and the actions mode=eval takes on them (the real policy, fast paths
    as the run had them, DETERMINISTIC); with several `keys` (dict observations) {key: observations} of each."""
    from unified.config.run_folder import load_run_config
    from unified.loop.experiment import Experiment

    cfg = load_run_config(run)
    cfg.env.num_envs, cfg.env.eval_num_envs = 1, 1
    experiment = Experiment(cfg, scratch)
    experiment.load_weights(str(run), full=False)
    policy = experiment.algo.collect_policy
    policy.eval()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = experiment.eval_env.rollout(OBSERVATIONS, policy, break_when_any_done=False).reshape(-1)
    if tuple(keys) != ("observation",):
        return {key: rollout[key] for key in keys}, rollout["action"]
    return rollout["observation"], rollout["action"]


def assert_same_actions(got: np.ndarray, want: torch.Tensor, discrete: bool) -> None:
    assert got.shape[0] == OBSERVATIONS
    if discrete:
        want = want.argmax(-1) if want.ndim > 1 else want  # a one-hot action spec: the exported index
        assert got.dtype == np.int64 and np.array_equal(got, want.numpy())
    else:
        assert got.shape == tuple(want.shape) and float(np.abs(got - want.numpy()).max()) < 1e-5


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    out = {}
    for name, overrides in RUNS.items():
        run_config([*overrides, *SHORT], root / name)
        observations, actions = recorded(root / name, root / f"{name}_scratch")
        np.save(root / f"{name}_obs.npy", observations.numpy())
        out[name] = SimpleNamespace(dir=root / name, observations=observations, actions=actions)
    return SimpleNamespace(root=root, **out)


@pytest.mark.parametrize("fmt", ["torchscript", pytest.param("onnx", marks=needs_onnxruntime)])
def test_exports_act_as_mode_eval_without_unified_or_torchrl(runs, tmp_path, fmt):
    """MLP, continuous and CNN runs, each exported and run in a fresh process that cannot import unified,
    torchrl or tensordict: the actions mode=eval takes on 200 recorded observations."""
    jobs, exported = [], {}
    for name in RUNS:
        path, metadata = export.export_run(
            getattr(runs, name).dir, fmt, out=str(tmp_path / f"{name}{export.FORMATS[fmt]}")
        )
        exported[name] = (path, metadata)
        jobs.append(
            {
                "file": str(path),
                "inputs": {"observation": str(runs.root / f"{name}_obs.npy")},
                "action": str(tmp_path / f"{name}_action.npy"),
            }
        )
    metas = run_exports(fmt, jobs)
    for name, (path, metadata) in exported.items():
        run = getattr(runs, name)
        discrete = metadata["action"]["kind"] == "discrete"
        assert discrete == (name != "continuous")
        assert_same_actions(np.load(tmp_path / f"{name}_action.npy"), run.actions, discrete)
        meta = metas[str(path)]
        assert meta == metadata and meta["format"] == fmt and meta["algo"] == RUNS[name][1].split("=")[1]
        assert meta["inputs"] == [
            {
                "name": "observation",
                "shape": list(run.observations.shape[1:]),
                "dtype": str(run.observations.dtype).removeprefix("torch."),
            }
        ]
    assert exported["cnn"][1]["inputs"][0]["dtype"] == "uint8"  # Catch's frames as the env gives them
    assert exported["continuous"][1]["action"]["low"] == [-2.0] and exported["continuous"][1]["action"]["high"] == [2.0]


DICT_RUNS = {  # env=robotics keeps FetchReach's dict: the policy reads observation and desired_goal
    "sac": ["env=robotics", "env.id=FetchReach-v4", "algo=sac", "algo.learning_starts=64", "algo.batch_size=16"],
    "ppo": ["env=robotics", "env.id=FetchReach-v4", "algo=ppo", "algo.steps_per_batch=32"],
}
DICT_KEYS = {"observation": [10], "desired_goal": [3]}


@pytest.fixture(scope="module")
def dict_runs(tmp_path_factory):
    pytest.importorskip("gymnasium_robotics", reason="gymnasium-robotics is not installed")
    root = tmp_path_factory.mktemp("export_dict")
    out = {}
    for name, overrides in DICT_RUNS.items():
        run_config([*overrides, *SHORT, "env.num_envs=2"], root / name)
        observations, actions = recorded(root / name, root / f"{name}_scratch", list(DICT_KEYS))
        files = {}
        for key, value in observations.items():
            files[key] = str(root / f"{name}_{key}.npy")
            np.save(files[key], value.numpy())
        out[name] = SimpleNamespace(dir=root / name, files=files, actions=actions)
    return out


@pytest.mark.parametrize("fmt", ["torchscript", pytest.param("onnx", marks=needs_onnxruntime)])
def test_a_dict_observation_run_exports_and_acts_as_mode_eval(dict_runs, tmp_path, fmt):
    """SAC and PPO on FetchReach's dict observations: one named input per key the policy reads, and in a process
    without unified or torchrl the actions mode=eval takes on 200 recorded observations (max abs diff < 1e-5)."""
    jobs, exported = [], {}
    for name, run in dict_runs.items():
        path, metadata = export.export_run(run.dir, fmt, out=str(tmp_path / f"{name}{export.FORMATS[fmt]}"))
        exported[name] = (path, metadata)
        jobs.append({"file": str(path), "inputs": run.files, "action": str(tmp_path / f"{name}_action.npy")})
    metas = run_exports(fmt, jobs)
    for name, (path, metadata) in exported.items():
        assert metas[str(path)] == metadata and metadata["network"] == "dict"
        assert metadata["inputs"] == [{"name": k, "shape": s, "dtype": "float32"} for k, s in DICT_KEYS.items()]
        assert_same_actions(np.load(tmp_path / f"{name}_action.npy"), dict_runs[name].actions, discrete=False)


class TwoKeyNet(nn.Module):
    """Q-values from two observation entries (no env has dict observations yet)."""

    def __init__(self):
        super().__init__()
        self.position, self.velocity = nn.Linear(3, 8), nn.Linear(2, 8)
        self.out = nn.Linear(8, 4)

    def forward(self, position, velocity):
        return self.out(torch.relu(self.position(position) + self.velocity(velocity)))


@pytest.mark.parametrize("fmt", ["torchscript", pytest.param("onnx", marks=needs_onnxruntime)])
def test_a_dict_observation_policy_exports_with_named_inputs(tmp_path, fmt):
    torch.manual_seed(0)
    policy = TensorDictSequential(
        TensorDictModule(TwoKeyNet(), in_keys=["position", "velocity"], out_keys=["action_value"]),
        QValueModule(action_space="categorical"),
    )
    module = export.exported_module(policy)
    assert module.input_names == ["position", "velocity"]
    inputs = {"position": torch.randn(OBSERVATIONS, 3), "velocity": torch.randn(OBSERVATIONS, 2)}
    from tensordict import TensorDict

    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        want = policy(TensorDict(inputs, batch_size=[OBSERVATIONS]))["action"]
    metadata = {"inputs": [{"name": k, "shape": list(v.shape[1:]), "dtype": "float32"} for k, v in inputs.items()]}
    example = [v[:2] for v in inputs.values()]
    if fmt == "torchscript":
        data, _ = export.torchscript_bytes(module, example, metadata)
    else:
        data = export.onnx_bytes(module, example, metadata)
    path = tmp_path / f"policy{export.FORMATS[fmt]}"
    export.write_new(path, data)
    files = {}
    for key, value in inputs.items():
        files[key] = str(tmp_path / f"{key}.npy")
        np.save(files[key], value.numpy())
    metas = run_exports(fmt, [{"file": str(path), "inputs": files, "action": str(tmp_path / "action.npy")}])
    assert metas[str(path)] == metadata
    assert_same_actions(np.load(tmp_path / "action.npy"), want, discrete=True)


def cli(*args: str) -> tuple[int, str]:
    """`unified-export ARGS` in this process: (exit status, stderr)."""
    err = io.StringIO()
    code = 0
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            export.main(list(args))
        except SystemExit as exit_:
            code = exit_.code
    return code, err.getvalue()


def assert_one_line(code: int, stderr: str, *fragments: str) -> None:
    lines = stderr.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("unified-export: "), stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


def test_a_recurrent_policy_is_refused_in_one_line(tmp_path):
    run = tmp_path / "lstm"
    run_config(["env=cartpole", "algo=ppo", "network=lstm", *SHORT], run)
    code, stderr = cli(str(run), "--out", str(tmp_path / "policy.pt"))
    assert_one_line(code, stderr, f"{run}'s policy is recurrent (network=lstm); export supports feed-forward policies")
    assert not (tmp_path / "policy.pt").exists()


def test_mistakes_are_one_line_and_an_existing_file_is_never_overwritten(runs, tmp_path, monkeypatch):
    (tmp_path / "empty").mkdir()
    assert_one_line(*cli(str(tmp_path / "nowhere")), "no such file or folder")
    assert_one_line(*cli(str(tmp_path / "empty")), "holds no config.yaml, so it is not a unified run")
    untrained = tmp_path / "untrained"
    untrained.mkdir()
    (untrained / "config.yaml").write_bytes((runs.mlp.dir / "config.yaml").read_bytes())
    assert_one_line(*cli(str(untrained)), "holds no checkpoint")
    assert_one_line(*cli(str(runs.mlp.dir), "--format", "tflite"), "--format tflite is unknown")
    assert_one_line(*cli(str(runs.mlp.dir), "--frobnicate"), "unrecognized arguments")
    assert_one_line(*cli(), "the following arguments are required: run")
    existing = tmp_path / "policy.pt"
    existing.write_bytes(b"mine")
    assert_one_line(*cli(str(runs.mlp.dir), "--out", str(existing)), "already exists and exports never overwrite")
    assert existing.read_bytes() == b"mine"
    monkeypatch.setitem(sys.modules, "onnx", None)  # as if unified[export] were not installed
    assert_one_line(
        *cli(str(runs.mlp.dir), "--format", "onnx", "--out", str(tmp_path / "p.onnx")), "pip install unified[export]"
    )
    assert not (tmp_path / "p.onnx").exists()


def test_the_default_file_goes_into_the_run_folder_under_a_free_name(runs, tmp_path):
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(runs.mlp.dir, copy)
    first, _ = export.export_run(copy)
    second, _ = export.export_run(copy)
    assert (first.name, second.name) == ("policy.pt", "policy_1.pt")
    assert first.read_bytes()[:2] == b"PK"  # a TorchScript archive (zip)
    assert not list(copy.glob(".policy*"))  # no temporary file left


def test_a_file_that_appears_meanwhile_is_not_overwritten(tmp_path):
    path = tmp_path / "policy.pt"
    path.write_bytes(b"mine")
    with pytest.raises(UserError, match="never overwrite"):
        export.write_new(path, b"export")
    assert path.read_bytes() == b"mine" and sorted(p.name for p in tmp_path.iterdir()) == ["policy.pt"]
