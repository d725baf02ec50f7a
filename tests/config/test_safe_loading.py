"""Issue 13: nothing in a file a user was given runs as code.

A payload that would create a marker file if it ran (a pickle whose __reduce__ calls os.system or
exec, a torch.save of one, a `!!python/object/apply` YAML tag, garbage for JSON and CSV) is planted
in every file of a DQN and a SAC checkpoint (and in its run's config.yaml, summary.json,
metrics.csv) and of a recorded dataset, one file at a time on a fresh copy; then every operation
that reads that file runs: resume, mode=eval, mode=record, DAgger's expert, unified-replay,
unified-report, algo=bc. The marker never appears, and each operation either succeeds or is a
UserError (in-process) / exit 2 with one line on stderr (CLI). The counts of payloads planted and
operations run are printed at the end (docs/reliability.md quotes them).

Also here: replay buffers checkpoint only their filled rows and restore exactly (wrap-around
included: the same rows, length, cursor, so later extend/sample calls match), A2C's own buffer is
checkpointed, and damaged buffer files are refused in one line.
"""

from __future__ import annotations

import io
import json
import os
import pickle
import re
import shlex
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
import yaml
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from unified.common.errors import UserError
from unified.common.safe_io import read_run_config
from unified.loop import checkpoint as ckpt

from conftest import ROOT, TINY, UNIFIED_RUN, compose_config, run_config

BIN = Path(sys.executable).parent
UNIFIED_REPLAY, UNIFIED_REPORT = str(BIN / "unified-replay"), str(BIN / "unified-report")
DQN = ["env=cartpole", "algo=dqn", *TINY]
SAC = ["env=pendulum", "algo=sac", *TINY]
COUNTS: Counter = Counter()  # payloads planted, operations run (printed by the last test)


# ---------------------------------------------------------------------------- payloads
class _System:
    """Unpickled, runs `touch MARKER` through os.system."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {shlex.quote(str(self.marker))}",)


class _Exec:
    """Unpickled, creates MARKER through exec."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return exec, (f"import pathlib; pathlib.Path({str(self.marker)!r}).touch()",)


def yaml_payload(marker: Path) -> bytes:
    return f'seed: 0\nenv: !!python/object/apply:os.system ["touch {marker}"]\nalgo:\n  name: dqn\n'.encode()


def torch_payload(marker: Path) -> bytes:
    buf = io.BytesIO()
    torch.save({"algorithm": _Exec(marker)}, buf)
    return buf.getvalue()


def payload_for(path: Path, marker: Path) -> bytes:
    """What replaces `path`: code for the loader its kind of file would meet, garbage for text formats."""
    if path.suffix == ".yaml":
        return yaml_payload(marker)
    if path.suffix == ".pt":
        return torch_payload(marker)
    if path.suffix in (".json", ".csv"):
        return b'{"frames": [1, 2, \x00 not json, not a table'
    return pickle.dumps(_System(marker))  # raw tensor files, memmaps, checkpoints/latest, stats.md


def test_the_payloads_are_live(tmp_path):
    """Each payload does create the marker when loaded the unsafe way: the planting below means something."""
    marker = tmp_path / "marker"
    unsafe = [
        lambda: pickle.loads(pickle.dumps(_System(marker))),
        lambda: torch.load(io.BytesIO(torch_payload(marker)), weights_only=False),
        lambda: yaml.unsafe_load(yaml_payload(marker).decode()),
    ]
    for load in unsafe:
        load()
        assert marker.exists()
        marker.unlink()


# ---------------------------------------------------------------------------- the runs (trained once)
@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("safe_loading")
    run_config(DQN, root / "dqn")
    run_config(SAC, root / "sac")
    record = [
        "env=cartpole",
        "algo=dqn",
        "mode=record",
        f"checkpoint.load={root / 'dqn'}",
        "record.frames=64",
        "progress=none",
    ]
    run_config(record, root / "record")
    specs = {}
    for name, overrides in (("dqn", DQN), ("sac", SAC)):
        from unified.loop.experiment import Experiment

        e = Experiment(compose_config(overrides), root / "unused")
        specs[name] = (e.obs_shape, e.algo.action_spec)
    return SimpleNamespace(root=root, dqn=root / "dqn", sac=root / "sac", record=root / "record", specs=specs)


def _newest(run: Path) -> Path:
    return ckpt.find_checkpoint(run)


# ---------------------------------------------------------------------------- operations
def op_resume(run: Path, overrides, scratch: Path, spec):
    run_config([*overrides, "resume=true"], run)


def op_eval(run, overrides, scratch, spec):
    run_config([*overrides, "mode=eval", f"checkpoint.load={run}"], scratch / "eval")


def op_record(run, overrides, scratch, spec):
    run_config([*overrides, "mode=record", f"checkpoint.load={run}", "record.frames=8"], scratch / "record")


def op_replay(run, overrides, scratch, spec):
    from unified.replay.cli import replay

    replay(run, episodes=1, out=str(scratch / "replay.rrd"), max_steps=5)


def op_report(run, overrides, scratch, spec):
    from unified.report import load_runs

    load_runs([run])


def op_expert(run, overrides, scratch, spec):  # DAgger's algo.expert=RUN
    from unified.algorithms.dagger import load_expert

    load_expert(str(run), spec[0], spec[1], torch.device("cpu"))


CHECKPOINT_READERS = (op_eval, op_record, op_replay, op_expert, op_resume)  # resume last: it rewrites the run folder
READERS = {
    "latest": CHECKPOINT_READERS,
    "meta.json": CHECKPOINT_READERS,
    "state.pt": CHECKPOINT_READERS,
    "buffer": (op_resume,),
    "config.yaml": (op_replay, op_report, op_expert, op_resume),
    "summary.json": (op_report,),
    "metrics.csv": (op_report,),
}


def run_files(run: Path) -> dict[str, tuple]:
    """Every file of the newest checkpoint, checkpoints/latest and the run's own files, with their readers."""
    newest = _newest(run)
    out = {"checkpoints/latest": READERS["latest"]}
    for path in sorted(newest.rglob("*")):
        if path.is_file():
            kind = "buffer" if ckpt.BUFFERS in path.relative_to(newest).parts else path.name
            out[str(path.relative_to(run))] = READERS[kind]
    for name in ("config.yaml", "summary.json", "metrics.csv"):
        out[name] = READERS[name]
    return out


def plant_and_run(source: Path, relative: str, ops, overrides, spec, tmp: Path) -> None:
    """A fresh copy of `source` with a payload in `relative`; each op succeeds or raises UserError; no marker."""
    case = tmp / re.sub(r"[^A-Za-z0-9]+", "_", relative)
    copy, marker, scratch = case / "run", case / "MARKER", case / "scratch"
    shutil.copytree(source, copy)
    scratch.mkdir()
    target = copy / relative
    target.write_bytes(payload_for(target, marker))
    COUNTS["payloads"] += 1
    for op in ops:
        COUNTS["operations"] += 1
        try:
            op(copy, overrides, scratch, spec)
        except UserError as err:
            assert "\n" not in str(err), f"{op.__name__} on {relative}: a multi-line error: {err}"
            COUNTS["refused"] += 1
        assert not marker.exists(), f"{op.__name__} ran code planted in {relative}"


@pytest.mark.parametrize("kind", ["dqn", "sac"])
def test_a_payload_in_any_checkpoint_file_never_runs(runs, tmp_path, kind):
    source, overrides = getattr(runs, kind), {"dqn": DQN, "sac": SAC}[kind]
    files = run_files(source)
    assert sum(ckpt.BUFFERS in name for name in files) >= 10  # buffer.json and one file per field
    for relative, ops in files.items():
        plant_and_run(source, relative, ops, overrides, runs.specs[kind], tmp_path)


def op_bc(dataset: Path, scratch: Path):
    from unified.loop.experiment import Experiment

    Experiment(compose_config(["env=cartpole", "algo=bc", f"algo.dataset={dataset}", *TINY]), scratch / "bc")


def test_a_payload_in_any_dataset_file_never_runs(runs, tmp_path):
    dataset = runs.record / "dataset"
    files = sorted(str(p.relative_to(dataset)) for p in dataset.rglob("*") if p.is_file())
    assert len(files) >= 10 and "data/observation.memmap" in files
    for relative in files:
        case = tmp_path / re.sub(r"[^A-Za-z0-9]+", "_", relative)
        copy, marker = case / "dataset", case / "MARKER"
        shutil.copytree(dataset, copy)
        (copy / relative).write_bytes(payload_for(copy / relative, marker))
        COUNTS["payloads"] += 1
        COUNTS["operations"] += 1
        try:
            op_bc(copy, case)
        except UserError as err:
            assert "\n" not in str(err)
            COUNTS["refused"] += 1
        else:
            assert relative == "stats.md", f"a payload in {relative} was accepted"  # the one file nothing reads
        assert not marker.exists(), f"algo=bc ran code planted in {relative}"


def test_the_command_lines_answer_a_payload_in_one_line(runs, tmp_path):
    """unified-run (resume, bc), unified-replay, unified-report: exit 2, one stderr line, no marker (eval and
    record run in-process above: the same code behind the same CLI)."""
    dqn_field = next(p for p in sorted((_newest(runs.dqn) / ckpt.BUFFERS).rglob("*.bin")))
    cases = {  # name: (source, file to plant, command)
        "resume": (
            runs.dqn,
            dqn_field.relative_to(runs.dqn),
            lambda c: [UNIFIED_RUN, "resume=true", f"hydra.run.dir={c}"],
        ),
        "replay": (runs.sac, Path("config.yaml"), lambda c: [UNIFIED_REPLAY, str(c), "max_steps=5"]),
        "report": (
            runs.dqn,
            Path("config.yaml"),
            lambda c: [UNIFIED_REPORT, str(c), "--out", str(c.parent / "report")],
        ),
        "bc": (
            runs.record,
            Path("dataset/data/observation.memmap"),
            lambda c: [
                UNIFIED_RUN,
                "env=cartpole",
                "algo=bc",
                f"algo.dataset={c}",
                *TINY,
                f"hydra.run.dir={c.parent / 'bc'}",
            ],
        ),
    }
    started = {}
    for name, (source, relative, command) in cases.items():
        copy, marker = tmp_path / name / "run", tmp_path / name / "MARKER"
        shutil.copytree(source, copy)
        (copy / relative).write_bytes(payload_for(copy / relative, marker))
        COUNTS["payloads"] += 1
        COUNTS["operations"] += 1
        env = {**os.environ, "PYTHONHASHSEED": "0", "OMP_NUM_THREADS": "1"}
        started[name] = (
            subprocess.Popen(
                command(copy), cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
            ),
            marker,
        )
    for name, (proc, marker) in started.items():
        out, err = proc.communicate(timeout=240)
        lines = err.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and ": error:" in lines[0], (name, proc.returncode, err[-2000:])
        assert "Traceback" not in err and not marker.exists(), name
        print(f"{name}: {lines[0]}")
        COUNTS["refused"] += 1


CONFIG_DIR_PAYLOADS = {  # a preset in a user's --config-dir; `apply` is test_the_payloads_are_live's tag
    "apply": '# @package _global_\nseed: !!python/object/apply:os.system ["touch MARKER"]\n',
    "new": '# @package _global_\nalgo:\n  lr: !!python/object/new:os.system ["touch MARKER"]\n',
    "name": "# @package _global_\nseed: !!python/name:os.system\n",
    "nested": '# @package _global_\nenv:\n  x: [1, {y: !!python/object/apply:os.system ["touch MARKER"]}]\n',
}


@pytest.mark.parametrize("kind", sorted(CONFIG_DIR_PAYLOADS))
def test_a_python_tag_in_a_config_dir_preset_is_one_line_and_never_runs(tmp_path, kind):
    from conftest import run_cli, run_main

    marker, conf = tmp_path / "MARKER", tmp_path / "myconf"
    (conf / "experiment").mkdir(parents=True)
    preset = conf / "experiment" / "evil.yaml"
    preset.write_text(CONFIG_DIR_PAYLOADS[kind].replace("MARKER", str(marker)))
    before = preset.read_bytes()
    COUNTS["payloads"] += 1
    COUNTS["operations"] += 1
    work = tmp_path / "work"
    work.mkdir()
    run = run_cli if kind == "apply" else run_main  # the case in a process of its own; the rest in this one
    result = run("--config-dir", str(conf), "experiment=evil", *TINY, "hydra.run.dir=runs/x", cwd=work)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode == 2 and len(lines) == 1 and "Traceback" not in result.stderr, result.stderr[-3000:]
    assert f"{preset}, line " in lines[0] and "the tag !!python/" in lines[0] and "is refused" in lines[0], lines[0]
    assert not marker.exists(), "a tag in a --config-dir preset ran"
    assert not list(work.iterdir()), "a refused command left a folder"
    assert preset.read_bytes() == before  # the user's file is left as it was
    COUNTS["refused"] += 1


# ---------------------------------------------------------------------------- replay buffers: exact, filled rows only
CAPACITY = 10


def _buffer() -> TensorDictReplayBuffer:
    return TensorDictReplayBuffer(storage=LazyTensorStorage(CAPACITY), batch_size=4)


def _rows(start: int, n: int) -> TensorDict:
    g = torch.Generator().manual_seed(start)
    return TensorDict(
        {
            "observation": torch.randint(0, 256, (n, 3, 4, 4), dtype=torch.uint8, generator=g),
            "action": torch.arange(start, start + n),
            "next": {
                "observation": torch.randint(0, 256, (n, 3, 4, 4), dtype=torch.uint8, generator=g),
                "reward": torch.randn(n, 1, generator=g),
                "done": torch.rand(n, 1, generator=g) > 0.5,
            },
        },
        [n],
    )


def _filled(written: int) -> TensorDictReplayBuffer:
    rb, i = _buffer(), 0
    while i < written:
        n = min(3, written - i)
        rb.extend(_rows(i, n))
        i += n
    return rb


def _future(rb: TensorDictReplayBuffer) -> list:
    """What the buffer gives from here on, under a fixed RNG state: samples, an extend, more samples."""
    torch.manual_seed(1234)
    out = [rb.sample().clone() for _ in range(3)]
    out.append(rb.extend(_rows(1000, 4)).clone())
    out += [rb.sample().clone() for _ in range(3)]
    out.append(rb.storage._storage[: len(rb)].clone())
    return out


@pytest.mark.parametrize("written", [7, CAPACITY, 23], ids=["partly-filled", "full", "wrapped-around"])
def test_a_buffer_restores_exactly(tmp_path, written):
    rb = _filled(written)
    path = ckpt.save_checkpoint(tmp_path, written, {}, {}, {"replay": rb})
    length = min(written, CAPACITY)
    info = json.loads((path / ckpt.BUFFERS / "replay" / ckpt.BUFFER_INFO).read_text())
    assert (info["length"], info["cursor"], info["write_count"]) == (length, written % CAPACITY, written)
    for i, field in enumerate(info["fields"]):  # only the filled rows are on disk, pixels as uint8
        row = torch.empty(field["shape"][1:], dtype=getattr(torch, field["dtype"]))
        assert (path / ckpt.BUFFERS / "replay" / f"{i}.bin").stat().st_size == length * row.numel() * row.element_size()
    assert {tuple(f["key"]): f["dtype"] for f in info["fields"]}[("observation",)] == "uint8"

    fresh = _buffer()
    assert ckpt.load_replay_buffer(path, {"replay": fresh}, expect={"observation": ((3, 4, 4), torch.uint8)}) == {
        "replay": length
    }
    assert (
        len(fresh) == len(rb)
        and fresh.writer._cursor == rb.writer._cursor
        and fresh.writer._write_count == rb.writer._write_count
    )
    original, restored = _future(rb), _future(fresh)
    for a, b in zip(original, restored):
        if isinstance(a, torch.Tensor):
            assert torch.equal(a, b)
        else:
            assert set(a.keys(True, True)) == set(b.keys(True, True))
            assert all(torch.equal(a[k], b[k]) and a[k].dtype == b[k].dtype for k in a.keys(True, True))


def test_an_experiment_buffer_round_trips_through_its_checkpoint(runs, tmp_path):
    """The DQN run's own buffer: written once, read into a fresh experiment, written again: the same bytes."""
    from unified.loop.experiment import Experiment

    e = Experiment(compose_config(DQN), tmp_path / "again")
    e.load_weights(str(runs.dqn), full=True)
    saved = _newest(runs.dqn) / ckpt.BUFFERS / "replay"
    assert len(e.replay_buffer) == json.loads((saved / ckpt.BUFFER_INFO).read_text())["length"] == 512
    again = e.save() / ckpt.BUFFERS / "replay"
    for file in saved.iterdir():
        assert (again / file.name).read_bytes() == file.read_bytes(), file.name


def test_a2c_replay_buffer_is_in_the_checkpoint(tmp_path):
    """algo.replay=true: the experiment keeps A2C's buffer (wrapped around: 512 frames into 300); it is saved and
    restored exactly."""
    from unified.loop.experiment import Experiment

    overrides = [
        "env=cartpole",
        "algo=a2c",
        "algo.replay=true",
        "algo.buffer_size=300",
        "algo.learning_starts=64",
        *TINY,
    ]
    run_config(overrides, tmp_path / "run")
    info = json.loads((_newest(tmp_path / "run") / ckpt.BUFFERS / "replay" / ckpt.BUFFER_INFO).read_text())
    assert (info["length"], info["cursor"], info["write_count"]) == (300, 512 % 300, 512)
    e = Experiment(compose_config(overrides), tmp_path / "fresh")
    e.load_weights(str(tmp_path / "run"), full=True)
    buffer = e.replay_buffer
    assert len(buffer) == 300 and buffer.writer._cursor == 212 and buffer.writer._write_count == 512
    run_config([*overrides, "resume=true", "train.frames=768"], tmp_path / "run")  # and a resume carries on from it
    info = json.loads((_newest(tmp_path / "run") / ckpt.BUFFERS / "replay" / ckpt.BUFFER_INFO).read_text())
    assert (info["length"], info["cursor"], info["write_count"]) == (300, 768 % 300, 768)


# ---------------------------------------------------------------------------- damaged buffers: one line
def _damage(kind: str, folder: Path, ckpt_dir: Path, marker: Path) -> None:
    info_path = folder / ckpt.BUFFER_INFO
    info = json.loads(info_path.read_text())
    obs = next(i for i, f in enumerate(info["fields"]) if f["key"] == ["observation"])
    done = next(i for i, f in enumerate(info["fields"]) if f["key"] == ["next", "done"])
    if kind == "truncated field":
        data = (folder / f"{obs}.bin").read_bytes()
        (folder / f"{obs}.bin").write_bytes(data[:-1])
    elif kind == "wrong dtype":  # the same bytes read as int8
        info["fields"][obs]["dtype"] = "int8"
    elif kind == "wrong shape":  # the same bytes, another row shape
        info["fields"][obs]["shape"] = [info["length"], 4, 3, 4]
    elif kind == "impossible cursor":
        info["cursor"] = info["length"] - 1
    elif kind == "other capacity":
        info["capacity"] = CAPACITY + 1
    elif kind == "not booleans":
        raw = bytearray((folder / f"{done}.bin").read_bytes())
        raw[0] = 7
        (folder / f"{done}.bin").write_bytes(bytes(raw))
    elif kind == "planted sampler state":
        info["sampler_state"] = True
        (folder / ckpt.SAMPLER_STATE).write_bytes(torch_payload(marker))
    elif kind == "missing buffer":
        shutil.rmtree(folder)
        return
    elif kind == "TorchRL's old dump":
        shutil.rmtree(ckpt_dir / ckpt.BUFFERS)
        (ckpt_dir / ckpt.OLD_BUFFER).mkdir()
        (ckpt_dir / ckpt.OLD_BUFFER / "prefetch.pkl").write_bytes(pickle.dumps(_System(marker)))
        return
    elif kind == "tampered json":
        info_path.write_text('{"format": "unified-replay-buffer", "version": 1, "capacity": "10", "length": [3]}')
        return
    info_path.write_text(json.dumps(info))


DAMAGE = [
    "truncated field",
    "wrong dtype",
    "wrong shape",
    "impossible cursor",
    "other capacity",
    "not booleans",
    "planted sampler state",
    "missing buffer",
    "TorchRL's old dump",
    "tampered json",
]


@pytest.mark.parametrize("kind", DAMAGE)
def test_a_damaged_buffer_is_one_line(tmp_path, kind):
    path = ckpt.save_checkpoint(tmp_path, 7, {}, {}, {"replay": _filled(7)})
    marker = tmp_path / "MARKER"
    _damage(kind, path / ckpt.BUFFERS / "replay", path, marker)
    fresh = _buffer()
    with pytest.raises(UserError) as err:
        ckpt.load_replay_buffer(path, {"replay": fresh}, expect={"observation": ((3, 4, 4), torch.uint8)})
    assert "\n" not in str(err.value) and str(path) in str(err.value)
    assert len(fresh) == 0 and not marker.exists()


# ---------------------------------------------------------------------------- config.yaml and the code itself
@pytest.mark.parametrize(
    "text",
    [
        'env: !!python/object/apply:os.system ["touch MARKER"]\n',
        "env: [unclosed\n",
        "- a list\n",
        "a: ${missing}\n",
        "a: 1\na: 2\n",
    ],
)
def test_the_config_reader_refuses_anything_but_a_plain_mapping(tmp_path, text):
    path = tmp_path / "config.yaml"
    path.write_text(text.replace("MARKER", str(tmp_path / "MARKER")))
    with pytest.raises(UserError) as err:
        read_run_config(path)
    assert "\n" not in str(err.value) and str(path) in str(err.value) and not (tmp_path / "MARKER").exists()
    assert read_run_config(_plain(tmp_path)).algo.lr == 1e-5  # floats as OmegaConf reads them


def _plain(tmp_path: Path) -> Path:
    path = tmp_path / "plain.yaml"
    path.write_text("algo:\n  lr: 1e-5\n  name: dqn\n")
    return path


def test_no_unsafe_loader_is_left_in_the_code():
    pattern = re.compile(r"pickle\.load|\.loads\(|allow_pickle=True|weights_only=False|yaml\.load\(|yaml\.unsafe_load")
    hits = [
        f"{p.relative_to(ROOT)}:{n}"
        for p in sorted((ROOT / "unified").rglob("*.py"))
        for n, line in enumerate(p.read_text().splitlines(), 1)
        if pattern.search(line) and "json.loads" not in line
    ]
    assert not hits, hits


def test_counts(capsys):
    """Last in the file: what the planting tests did (docs/reliability.md quotes these numbers)."""
    if COUNTS["payloads"]:
        with capsys.disabled():
            print(
                f"\nsafe loading: {COUNTS['payloads']} payloads planted, {COUNTS['operations']} operations run, "
                f"{COUNTS['refused']} refused with one line, marker never created"
            )
        assert COUNTS["operations"] >= COUNTS["payloads"] > 0
