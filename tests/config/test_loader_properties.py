"""Issue 24: property tests of every loader of a file a user may hand over.

Random and mutated bytes, JSON and CSV go into a dataset, a checkpoint (meta.json, state.pt, a replay
buffer's buffer.json and field files) and a run folder (metrics.csv, eval.csv, updates.csv, summary.json,
config.yaml); each loader, called in-process, either succeeds or raises a UserError whose message is one
line, never another exception; no marker is created and every input file is byte-identical afterwards.
The files are built by unified's own writers (DatasetWriter, save_checkpoint, CSVLogger), so a change of
their format keeps these tests meaningful.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from pathlib import Path

import pytest
import torch
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, LazyTensorStorage, OneHot, TensorDictReplayBuffer, Unbounded

from unified.common.errors import UserError
from unified.common.safe_io import read_json, read_run_config
from unified.common.specs import check_transitions
from unified.datasets import DatasetWriter, describe_action_spec, describe_observation, load_dataset
from unified.loggers.csv import CSVLogger
from unified.loop import checkpoint as ckpt
from unified.metrics import Window
from unified.report.runs import load_runs, read_curve

PROPERTY = settings(
    deadline=None,
    derandomize=True,
    max_examples=25,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
ACTIONS = Categorical(3)
CAPACITY = 10


# ---------------------------------------------------------------------------- helpers
def fingerprint(root: Path) -> dict[str, tuple[int, str]]:
    """Every file under `root`: its size and sha256 (a file added, removed, grown or changed shows)."""
    return {
        str(p.relative_to(root)): (p.stat().st_size, hashlib.sha256(p.read_bytes()).hexdigest())
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def one_line_or_success(call) -> bool:
    """True when `call()` succeeded, False when it raised a one-line UserError; anything else fails."""
    try:
        call()
    except UserError as err:
        message = str(err)
        assert message and "\n" not in message, f"a multi-line error: {message!r}"
        event("refused in one line")
        return False
    event("succeeded")
    return True


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**20), 10**20) | st.floats() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=6,
)


@st.composite
def mutated_bytes(draw, original: bytes) -> bytes:
    """`original` truncated, padded, with bytes overwritten, or replaced by random bytes."""
    kind = draw(st.sampled_from(["truncate", "pad", "overwrite", "random", "empty"]))
    if kind == "truncate":
        return original[: draw(st.integers(0, max(0, len(original) - 1)))]
    if kind == "pad":
        return original + draw(st.binary(min_size=1, max_size=64))
    if kind == "overwrite" and original:
        data = bytearray(original)
        for _ in range(draw(st.integers(1, 8))):
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
        return bytes(data)
    if kind == "empty":
        return b""
    return draw(st.binary(max_size=256))


@st.composite
def mutated_json(draw, original: bytes) -> bytes:
    """`original` (a JSON document) with one value somewhere in it replaced, one key removed, or the text garbled."""
    kind = draw(st.sampled_from(["bytes", "value", "number"]))
    if kind == "bytes":
        return draw(mutated_bytes(original))
    doc = json.loads(original)
    numbers = list(_whole_numbers(doc))
    if kind == "number" and numbers:  # a count or a shape made larger, smaller or negative
        *path, last = draw(st.sampled_from(numbers))
        parent = doc
        for key in path:
            parent = parent[key]
        parent[last] = draw(st.sampled_from([parent[last] * 2, parent[last] + 1, parent[last] - 1, -1, 2**40]))
        return json.dumps(doc).encode()
    node, path = doc, []
    while isinstance(node, (dict, list)) and node and draw(st.booleans()):
        key = draw(st.sampled_from(sorted(node) if isinstance(node, dict) else list(range(len(node)))))
        path.append(key)
        node = node[key]
    if not path:
        return json.dumps(draw(json_values)).encode()
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    if isinstance(parent, dict) and draw(st.booleans()):
        del parent[path[-1]]
    else:
        parent[path[-1]] = draw(json_values)
    return json.dumps(doc).encode()


def _whole_numbers(node, path=()):
    """The paths of the whole numbers (not booleans) inside a JSON document."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _whole_numbers(value, (*path, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _whole_numbers(value, (*path, i))
    elif type(node) is int:
        yield path


def mutation_for(path: Path):
    return mutated_json(path.read_bytes()) if path.suffix == ".json" else mutated_bytes(path.read_bytes())


@st.composite
def mutated_csv(draw, original: bytes) -> bytes:
    """A run's CSV with bytes mutated, non-UTF-8 bytes put in, a row replaced by text, or rows dropped."""
    kind = draw(st.sampled_from(["bytes", "not utf-8", "garbage row", "dropped rows", "text"]))
    lines = original.decode().splitlines(keepends=True)
    if kind == "bytes":
        return draw(mutated_bytes(original))
    if kind == "not utf-8":
        at = draw(st.integers(0, len(original)))
        return original[:at] + draw(st.sampled_from([b"\xff", b"\xc3\x28", b"\xe2\x82", b"\x80abc"])) + original[at:]
    if kind == "garbage row":
        i = draw(st.integers(0, len(lines) - 1))
        lines[i] = draw(st.text(max_size=30)) + "\n"
        return "".join(lines).encode()
    if kind == "dropped rows":
        return "".join(lines[: draw(st.integers(0, len(lines) - 1))]).encode()
    return draw(st.text(max_size=200)).encode()


def _fresh(source: Path) -> tuple[tempfile.TemporaryDirectory, Path]:
    tmp = tempfile.TemporaryDirectory()
    copy = Path(tmp.name) / source.name
    shutil.copytree(source, copy)
    return tmp, copy


# ---------------------------------------------------------------------------- what is mutated (built once)
def _transitions(n: int, t: int, seed: int = 0) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    done = torch.rand(n, t, 1, generator=g) > 0.7
    return TensorDict(
        {
            "observation": torch.randn(n, t, 4, generator=g),
            "action": torch.randint(0, 3, (n, t), generator=g),
            "next": {
                "observation": torch.randn(n, t, 4, generator=g),
                "reward": torch.randn(n, t, 1, generator=g),
                "done": done,
                "terminated": done.clone(),
            },
        },
        [n, t],
    )


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    root = tmp_path_factory.mktemp("loader_properties")
    # a dataset, written by the writer mode=record uses
    td = _transitions(2, 6)
    info = {
        "env": "test",
        "demonstrator": "hand",
        "observation": describe_observation((4,), torch.float32),
        "action": describe_action_spec(ACTIONS),
    }
    writer = DatasetWriter(root / "recorded", 2, 6, td, info)
    writer.write(td)
    dataset, _ = writer.finish(window=3)
    # a checkpoint with a replay buffer, written by save_checkpoint
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(CAPACITY), batch_size=4)
    rb.extend(_transitions(1, 7, seed=1).reshape(-1))
    state = {"algorithm": {"modules": {"w": torch.randn(3, 2)}}, "counters": {"frames": 7}}
    checkpoint = ckpt.save_checkpoint(root / "run", 7, {"env": "test", "algo": "dqn"}, state, {"replay": rb})
    # a run folder's own files, written by the CSV logger and as the experiment writes them
    run = root / "run"
    logger = CSVLogger(run)
    for i in range(1, 4):
        logger.log_window("train", Window(i, 16 * i, 0.1 * i, float(i), None))
        logger.log_window("eval", Window(i, 16 * i, 0.1 * i, float(i), 2.0 * i))
        logger.log_scalars(16 * i, 0.1 * i, {"loss": 0.5 / i, **({"entropy": 0.1} if i > 1 else {})})
    position = logger.position()
    logger.close()
    (run / "config.yaml").write_text("env:\n  name: test\nalgo:\n  name: dqn\nseed: 0\nmetrics:\n  window: 16\n")
    summary = {"max_reward": 3.0, "steps_to_max": 48, "time_to_max": 0.3, "mean_step_ms": 1.0, "frames": 48}
    (run / "summary.json").write_text(json.dumps({**summary, "seconds": 0.3, "eval": {}}))
    return dataset, checkpoint, run, position


def test_the_sources_load(sources):
    """Unmutated, every loader below succeeds: the refusals the properties see come from the mutations."""
    dataset, checkpoint, run, position = sources
    load_dataset(dataset).check((4,), ACTIONS)
    ckpt.read_checkpoint(checkpoint)
    fresh = TensorDictReplayBuffer(storage=LazyTensorStorage(CAPACITY), batch_size=4)
    assert ckpt.load_replay_buffer(checkpoint, {"replay": fresh}) == {"replay": 7}
    check_transitions(fresh.storage[:7], ACTIONS, "buffer", "fix", index_limit=CAPACITY)
    logger = CSVLogger(run)
    for f in logger.files.values():
        f.check_kept_rows(3)
    logger.close()
    assert position == {"train": 3, "eval": 3, "updates": 3}
    assert len(read_curve(run / "metrics.csv")) == 3 and load_runs([run])[0].summary["frames"] == 48


# ---------------------------------------------------------------------------- datasets
DATASET_FILES = [
    "dataset.json",
    "stats.json",
    "data/meta.json",
    "data/next/meta.json",
    "data/action.memmap",
    "data/episode.memmap",
    "data/observation.memmap",
    "data/next/done.memmap",
    "data/next/reward.memmap",
    "data/next/terminated.memmap",
]


@settings(PROPERTY, max_examples=60)
@given(data=st.data(), relative=st.sampled_from(DATASET_FILES))
def test_a_mutated_dataset_loads_or_is_one_line_and_stays_as_it_was(sources, data, relative):
    tmp, copy = _fresh(sources[0])
    with tmp:
        target = copy / relative
        target.write_bytes(data.draw(mutation_for(target)))
        before = fingerprint(copy)
        one_line_or_success(lambda: load_dataset(copy).check((4,), ACTIONS))
        assert fingerprint(copy) == before


def test_a_dataset_whose_meta_json_claims_more_rows_is_refused_and_not_grown(sources):
    """The issue's case: tensordict's meta.json says 2x the rows; tensordict's own loader extends the files."""
    tmp, copy = _fresh(sources[0])
    with tmp:
        meta = json.loads((copy / "data/meta.json").read_text())
        for value in meta.values():
            if isinstance(value, dict) and "shape" in value:
                value["shape"][0] *= 2
        meta["shape"] = [meta["shape"][0] * 2]
        (copy / "data/meta.json").write_text(json.dumps(meta))
        before = fingerprint(copy)
        with pytest.raises(UserError, match="data/meta.json does not match dataset.json") as err:
            load_dataset(copy)
        assert "\n" not in str(err.value) and fingerprint(copy) == before


@pytest.mark.parametrize(
    "field, value, problem",
    [
        ("action", 11924, "actions range over"),
        ("action", -1, "actions range over"),
        ("next/done", 7, "values other than true/false"),
        ("episode", 99, "episode ids"),
        ("next/reward", float("nan"), "nan or inf rewards"),
    ],
)
def test_a_value_altered_in_place_is_one_line(sources, field, value, problem):
    """Sizes and descriptions intact, one value out of range (the issue's padded action file, after its
    dataset.json was made to agree): refused when loaded or checked against the env, naming the field."""
    tmp, copy = _fresh(sources[0])
    with tmp:
        info = json.loads((copy / "dataset.json").read_text())["fields"][field]
        dtype = getattr(torch, info["dtype"])
        raw = bytearray((copy / "data" / f"{field}.memmap").read_bytes())
        item = torch.empty((), dtype=dtype).element_size()
        cell = torch.tensor([value], dtype=torch.float32 if dtype == torch.float32 else torch.int64)
        encoded = cell.to(dtype).view(torch.uint8) if dtype != torch.bool else torch.tensor([value], dtype=torch.uint8)
        raw[5 * item : 6 * item] = bytes(encoded.tolist())
        (copy / "data" / f"{field}.memmap").write_bytes(bytes(raw))
        before = fingerprint(copy)
        with pytest.raises(UserError, match=problem) as err:
            load_dataset(copy).check((4,), ACTIONS)
        assert "\n" not in str(err.value) and str(copy) in str(err.value) and fingerprint(copy) == before


def test_a_loaded_dataset_never_writes_its_files(sources):
    """The arrays are copy-on-write maps of files opened read-only: writing into them changes only memory."""
    tmp, copy = _fresh(sources[0])
    with tmp:
        before = fingerprint(copy)
        demos = load_dataset(copy)
        demos.data["action"][:] = 2
        demos.data["observation"].mul_(0)
        assert int(demos.data["action"].sum()) == 2 * len(demos)
        del demos
        assert fingerprint(copy) == before


# ---------------------------------------------------------------------------- checkpoints and replay buffers
def _restore(checkpoint: Path) -> None:
    """What resume does with a checkpoint: read it, restore the buffer, check the restored rows' values."""
    ckpt.read_checkpoint(checkpoint)
    fresh = TensorDictReplayBuffer(storage=LazyTensorStorage(CAPACITY), batch_size=4)
    ckpt.load_replay_buffer(checkpoint, {"replay": fresh}, expect={"observation": ((4,), torch.float32)})
    if len(fresh):
        check_transitions(fresh.storage[: len(fresh)], ACTIONS, str(checkpoint), "fix", index_limit=CAPACITY)


@PROPERTY
@given(data=st.data())
def test_a_mutated_checkpoint_loads_or_is_one_line_and_stays_as_it_was(sources, data):
    checkpoint = sources[1]
    files = sorted(str(p.relative_to(checkpoint)) for p in checkpoint.rglob("*") if p.is_file())
    relative = data.draw(st.sampled_from(files))
    tmp, copy = _fresh(checkpoint)
    with tmp:
        target = copy / relative
        target.write_bytes(data.draw(mutation_for(target)))
        before = fingerprint(copy)
        one_line_or_success(lambda: _restore(copy))
        assert fingerprint(copy) == before


# ---------------------------------------------------------------------------- a run folder: resume and report
@PROPERTY
@given(data=st.data(), name=st.sampled_from(["metrics.csv", "eval.csv", "updates.csv"]))
def test_resume_cuts_a_mutated_csv_back_or_refuses_it_in_one_line_changing_nothing(sources, data, name):
    run, position = sources[2], sources[3]
    tmp, copy = _fresh(run)
    with tmp:
        (copy / name).write_bytes(data.draw(mutated_csv((copy / name).read_bytes())))
        logger = CSVLogger(copy)  # an emptied file gets its header back here, as a new run's would
        before = fingerprint(copy)
        try:
            if not one_line_or_success(lambda: logger.rewind(position)):
                assert fingerprint(copy) == before, "a refused resume changed the run's files"
        finally:
            logger.close()


@PROPERTY
@given(data=st.data(), name=st.sampled_from(["metrics.csv", "eval.csv", "summary.json", "config.yaml"]))
def test_the_report_reads_a_mutated_run_or_refuses_it_in_one_line(sources, data, name):
    run = sources[2]
    tmp, copy = _fresh(run)
    with tmp:
        target = copy / name
        new = data.draw(mutated_csv(target.read_bytes()) if target.suffix == ".csv" else mutation_for(target))
        target.write_bytes(new)
        before = fingerprint(copy)
        one_line_or_success(lambda: load_runs([copy]))
        one_line_or_success(lambda: read_curve(copy / "metrics.csv"))
        assert fingerprint(copy) == before


@PROPERTY
@given(raw=st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_the_json_and_yaml_readers_take_any_bytes(tmp_path_factory, raw):
    folder = tmp_path_factory.mktemp("raw", numbered=True)
    (folder / "x.json").write_bytes(raw)
    (folder / "config.yaml").write_bytes(raw)
    one_line_or_success(lambda: read_json(folder / "x.json", "fix it"))
    one_line_or_success(lambda: read_run_config(folder / "config.yaml"))
    assert (folder / "x.json").read_bytes() == raw == (folder / "config.yaml").read_bytes()


# ---------------------------------------------------------------------------- the shared check of loaded rows
def _rows(action: torch.Tensor, **extra) -> TensorDict:
    n = action.shape[0]
    return TensorDict({"action": action, "next": {"done": torch.zeros(n, 1, dtype=torch.bool)}, **extra}, [n])


@pytest.mark.parametrize(
    "spec, rows, problem",
    [
        (Categorical(3), _rows(torch.tensor([0, 2, 3])), "actions range over 0..3, this env's are 0..2"),
        (Categorical(3), _rows(torch.tensor([0.0, 1.5, 2.0])), "not a whole number"),
        (Categorical(3), _rows(torch.tensor([[0], [1], [2]])), "shape"),
        (OneHot(3), _rows(torch.tensor([[1, 0, 0], [1, 1, 0]], dtype=torch.bool)), "not a one-hot row"),
        (OneHot(3), _rows(torch.tensor([[0, 0, 0], [0, 1, 0]]), index=torch.tensor([0, 1])), "not a one-hot row"),
        (Unbounded(shape=(2,)), _rows(torch.tensor([[0.0, float("inf")]])), "nan or inf"),
        (Categorical(3), _rows(torch.tensor([0, 1]), index=torch.tensor([0, 10])), "index holds 0..10"),
        (
            Categorical(3),
            TensorDict({"action": torch.tensor([0, 1]), "done": torch.tensor([[0], [1]])}, [2]),
            "done holds int64",
        ),
        (
            Categorical(3),
            TensorDict({"action": torch.tensor([0]), "next": {"reward": torch.tensor([[float("nan")]])}}, [1]),
            "nan or inf rewards",
        ),
    ],
)
def test_check_transitions_refuses_rows_no_env_with_that_spec_produced(spec, rows, problem):
    with pytest.raises(UserError, match=problem) as err:
        check_transitions(rows, spec, "where", "the fix", index_limit=CAPACITY)
    assert str(err.value).startswith("where: ") and str(err.value).endswith("; the fix")


def test_check_transitions_accepts_what_an_env_produces():
    check_transitions(_rows(torch.tensor([0, 1, 2]), index=torch.tensor([0, 1, 9])), Categorical(3), "w", "f", 10)
    check_transitions(_rows(torch.eye(3, dtype=torch.bool)), OneHot(3), "w", "f")
    bounded = Bounded(-torch.ones(2), torch.ones(2), (2,))
    check_transitions(_rows(torch.tensor([[-1.0, 1.0], [0.0, 0.5]])), bounded, "w", "f")
    check_transitions(_rows(torch.zeros(0, 2)), bounded, "w", "f")  # an empty buffer
    with pytest.raises(UserError, match="outside this env's bounds"):
        check_transitions(_rows(torch.tensor([[-1.0, 1.01]])), bounded, "w", "f")
