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

import errno
import hashlib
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

from unified.common import durable_io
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


def test_a_raw_pickle_or_a_non_utf8_log_is_refused_on_the_command_line_in_exactly_one_line(runs, tmp_path):
    """resume=true with a raw pickle as state.pt (torch warned about its protocol first: two more lines), and with
    bytes that are not UTF-8 in metrics.csv (a UnicodeDecodeError traceback): stderr is our one line, exit 2."""
    cases = {
        "pickle": (str(_newest(runs.dqn).relative_to(runs.dqn) / "state.pt"), None, "state.pt is corrupt"),
        "metrics": ("metrics.csv", b"window,frames,seconds,reward\n1,256,0.01,\xff16.0\n", "metrics.csv holds bytes"),
    }
    started = {}
    for name, (relative, payload, _) in cases.items():
        copy, marker = tmp_path / name / "run", tmp_path / name / "MARKER"
        shutil.copytree(runs.dqn, copy)
        (copy / relative).write_bytes(payload if payload is not None else pickle.dumps(_System(marker)))
        env = {**os.environ, "PYTHONHASHSEED": "0", "OMP_NUM_THREADS": "1"}
        command = [UNIFIED_RUN, "resume=true", f"hydra.run.dir={copy}"]
        started[name] = (
            subprocess.Popen(command, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
            marker,
            fingerprint(copy),
            copy,
        )
    for name, (proc, marker, before, copy) in started.items():
        _, err = proc.communicate(timeout=240)
        lines = err.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1, (name, proc.returncode, err[-2000:])
        assert lines[0].startswith("unified-run: error: ") and cases[name][2] in lines[0], lines[0]
        assert not marker.exists() and fingerprint(copy) == before, name


def _garbage_row(text: str) -> bytes:
    header, rest = text.split("\n", 1)
    return f"{header}\nnot,a,row,at,all\n{rest}".encode()


LOG_DAMAGE = {  # id: (file, damaged bytes from its text, what the line says)
    "eval-header": ("eval.csv", lambda text: text.replace("window,", "windwo,", 1).encode(), "its header"),
    "updates-garbage-row": ("updates.csv", _garbage_row, "line 2 is not a row of"),
    "updates-not-utf8": ("updates.csv", lambda text: text.encode("utf-16"), "not UTF-8"),
    "metrics-rows-lost": ("metrics.csv", lambda text: "".join(text.splitlines(True)[:2]).encode(), "rows were lost"),
}


@pytest.mark.parametrize("case", LOG_DAMAGE)
def test_resume_refuses_a_damaged_log_in_one_line_changing_nothing(runs, tmp_path, case):
    name, damage, problem = LOG_DAMAGE[case]
    copy = tmp_path / "run"
    shutil.copytree(runs.dqn, copy)
    (copy / name).write_bytes(damage((copy / name).read_text()))
    before = fingerprint(copy)
    with pytest.raises(UserError, match=problem) as err:
        run_config([*DQN, "resume=true"], copy)
    message = str(err.value)
    assert "\n" not in message and str(copy / name) in message and "start a new run" in message
    assert fingerprint(copy) == before


# ---------------------------------------------------------------------------- issue 24: a full disk, one line
class _FullFile:
    """A binary file on a disk with `room` bytes left: a write past it raises ENOSPC (torch's zip writer then
    raises its own RuntimeError, "enforce fail at inline_container.cc", around it)."""

    def __init__(self, fh, room: int):
        self.fh, self.room = fh, room

    def write(self, data) -> int:
        self.room -= len(data)
        if self.room < 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        return self.fh.write(data)

    def __getattr__(self, name):
        return getattr(self.fh, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.fh.close()


def test_a_full_disk_inside_torch_save_is_the_disk_full_line(runs, tmp_path, monkeypatch):
    saves = []

    def full_after_the_first_checkpoint(path, mode="r", *args, **kwargs):
        fh = open(path, mode, *args, **kwargs)
        if Path(path).name != "state.pt" or "w" not in mode:
            return fh
        saves.append(path)
        return fh if len(saves) == 1 else _FullFile(fh, room=100)

    with pytest.raises(OSError) as err:  # the unit: torch's RuntimeError is the OSError it was raised from
        monkeypatch.setattr(durable_io, "open", lambda *a, **k: _FullFile(open(*a, **k), room=100), raising=False)
        durable_io.torch_save({"w": torch.zeros(1000)}, tmp_path / "state.pt")
    assert err.value.errno == errno.ENOSPC and err.value.filename == str(tmp_path / "state.pt")
    monkeypatch.setattr(durable_io, "open", full_after_the_first_checkpoint, raising=False)
    run = tmp_path / "run"
    with pytest.raises(UserError) as err:  # a run: the disk-full line, the first checkpoint kept whole
        run_config(DQN, run)
    assert str(err.value).startswith("disk full while writing") and "state.pt" in str(err.value)
    assert str(err.value).endswith(f"free space, then continue with resume=true hydra.run.dir={run}")
    assert (run / "checkpoints" / ckpt.LATEST).read_text() == "ckpt_000000000256"
    assert not list((run / "checkpoints").glob(".*")), "a half-written checkpoint was left behind"


@pytest.mark.parametrize("errno_", [errno.ENOSPC, errno.EDQUOT])
def test_recording_on_a_full_disk_is_one_line_and_leaves_no_temporary_folder(runs, tmp_path, monkeypatch, errno_):
    """mode=record reserved its memory maps' blocks with posix_fallocate (simulated full here; on a real full
    disk the mapped writes died of SIGBUS, exit 135, leaving .dataset.tmp<pid>/ behind)."""
    import unified.datasets.writer as writer

    def no_room(fd, offset, length):
        raise OSError(errno_, os.strerror(errno_))

    monkeypatch.setattr(writer.os, "posix_fallocate", no_room)
    record = tmp_path / "record"
    overrides = ["env=cartpole", "algo=dqn", "mode=record", f"checkpoint.load={runs.dqn}", "record.frames=64"]
    with pytest.raises(UserError) as err:
        run_config([*overrides, "progress=none"], record)
    assert str(err.value) == (
        f"disk full while writing {record / 'dataset'}; free space, then record again into a new hydra.run.dir"
    )
    assert not list(record.glob(".dataset.tmp*")) and not (record / "dataset").exists()


# ---------------------------------------------------------------------------- issue 24: nothing read is changed
def fingerprint(root: Path) -> dict[str, tuple[int, str]]:
    """Every file under `root` with its size and sha256: a file added, removed, grown or altered shows."""
    return {
        str(p.relative_to(root)): (p.stat().st_size, hashlib.sha256(p.read_bytes()).hexdigest())
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _edit_json(path: Path, edit) -> None:
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))


def damage_run(run: Path, kind: str) -> None:
    """A run folder's newest checkpoint truncated, padded (state.pt, or a replay-buffer field whose buffer.json
    was made to agree), or its meta.json edited."""
    newest = _newest(run)
    if kind == "truncated":
        data = (newest / "state.pt").read_bytes()
        (newest / "state.pt").write_bytes(data[: len(data) // 2])
    elif kind == "padded":
        with open(newest / "state.pt", "ab") as fh:
            fh.write(b"\x00" * 64)
    elif kind == "padded buffer":  # one more row of garbage, and buffer.json says so: sizes agree, values do not
        folder = newest / ckpt.BUFFERS / "replay"
        info = json.loads((folder / ckpt.BUFFER_INFO).read_text())
        action = next(a for a in info["arrays"] if a["key"] == ["action"])
        file = folder / action["files"][-1]  # its last chunk: the last stored action is its last 8 bytes
        raw = bytearray(file.read_bytes())
        raw[-8:] = (11924).to_bytes(8, "little")
        file.write_bytes(bytes(raw))
    elif kind == "edited":
        _edit_json(newest / "meta.json", lambda meta: meta.update(observation_shape=[5]))
    elif kind == "not utf-8":
        with open(run / "metrics.csv", "ab") as fh:
            fh.write(b"3,768,0.1,\xff\xfe\n")


def damage_dataset(dataset: Path, kind: str) -> None:
    """A dataset's action file truncated or padded (with dataset.json and meta.json made to agree: an
    out-of-range action), tensordict's meta.json claiming twice the rows (the issue), dataset.json edited."""
    action = dataset / "data" / "action.memmap"
    if kind == "truncated":
        action.write_bytes(action.read_bytes()[:-8])
    elif kind == "padded":
        action.write_bytes(action.read_bytes()[:-8] + (11924).to_bytes(8, "little"))
    elif kind == "edited":
        _edit_json(dataset / "data" / "meta.json", lambda meta: meta["action"].update(shape=[128]))
    elif kind == "edited dataset.json":
        _edit_json(dataset / "dataset.json", lambda info: info["fields"]["action"].update(shape=[63]))


def op_dagger(dataset: Path, scratch: Path):
    from unified.loop.experiment import Experiment

    Experiment(compose_config(["env=cartpole", "algo=dagger", f"algo.dataset={dataset}", *TINY]), scratch / "dagger")


def op_gail(dataset: Path, scratch: Path):
    from unified.loop.experiment import Experiment

    Experiment(compose_config(["env=cartpole", "algo=gail", f"algo.dataset={dataset}", *TINY]), scratch / "gail")


RUN_READERS = {"eval": op_eval, "record": op_record, "replay": op_replay, "report": op_report, "expert": op_expert}
RUN_DAMAGE = ["intact", "truncated", "padded", "edited"]


@pytest.mark.parametrize("kind", RUN_DAMAGE)
def test_reading_a_run_folder_changes_none_of_its_files(runs, tmp_path, kind):
    """mode=eval, mode=record, unified-replay, unified-report and DAgger's algo.expert on an intact or damaged
    copy of a run folder: each succeeds or refuses in one line, and the folder stays byte for byte as it was."""
    copy = tmp_path / "run"
    shutil.copytree(runs.dqn, copy)
    damage_run(copy, kind)
    before = fingerprint(copy)
    outcomes = {}
    for name, op in RUN_READERS.items():
        scratch = tmp_path / name
        scratch.mkdir()
        try:
            op(copy, DQN, scratch, runs.specs["dqn"])
            outcomes[name] = "read"
        except UserError as err:
            assert "\n" not in str(err), (name, str(err))
            outcomes[name] = "refused"
        assert fingerprint(copy) == before, f"{name} changed the run folder it read ({kind})"
    if kind == "intact":
        assert set(outcomes.values()) == {"read"}, outcomes
    elif kind != "padded":  # trailing bytes after state.pt's zip: torch may read it (nothing is changed either way)
        assert outcomes["eval"] == outcomes["record"] == outcomes["expert"] == "refused", outcomes


DATASET_DAMAGE = ["intact", "truncated", "padded", "edited", "edited dataset.json"]


@pytest.mark.parametrize("kind", DATASET_DAMAGE)
def test_reading_a_dataset_changes_none_of_its_files(runs, tmp_path, kind):
    """algo=bc / dagger / gail with algo.dataset on an intact or damaged copy: read or one line, never a changed
    file (tensordict's own loader grew the files that its meta.json called larger)."""
    copy = tmp_path / "dataset"
    shutil.copytree(runs.record / "dataset", copy)
    damage_dataset(copy, kind)
    before = fingerprint(copy)
    for op in (op_bc, op_dagger, op_gail) if kind == "intact" else (op_bc,):
        try:
            op(copy, tmp_path)
            assert kind == "intact", f"{op.__name__} accepted a {kind} dataset"
        except UserError as err:
            assert kind != "intact" and "\n" not in str(err), str(err)
        assert fingerprint(copy) == before, f"{op.__name__} changed the dataset it read ({kind})"


@pytest.mark.parametrize("kind", RUN_DAMAGE)
def test_exporting_changes_none_of_the_inputs(runs, tmp_path, kind):
    """unified-export (TorchScript, and ONNX where onnx is installed) of an intact or damaged copy of a run folder:
    written or one line, and the folder stays byte for byte as it was."""
    import importlib.util

    from unified.export import export_run

    copy = tmp_path / "run"
    shutil.copytree(runs.dqn, copy)
    damage_run(copy, kind)
    before = fingerprint(copy)
    formats = ["torchscript"] + (["onnx"] if importlib.util.find_spec("onnx") else [])
    outcomes = {}
    for fmt in formats:
        try:
            export_run(copy, fmt, out=str(tmp_path / f"policy.{fmt}"))
            outcomes[fmt] = "written"
        except UserError as err:
            assert "\n" not in str(err), (fmt, str(err))
            outcomes[fmt] = "refused"
        assert fingerprint(copy) == before, f"exporting to {fmt} changed the run folder it read ({kind})"
    if kind == "intact":
        assert set(outcomes.values()) == {"written"}, outcomes
    elif kind != "padded":  # trailing bytes after state.pt's zip: torch may read it (nothing is changed either way)
        assert set(outcomes.values()) == {"refused"}, outcomes


RUN_OUTPUTS = {"metrics.csv", "eval.csv", "updates.csv", "summary.json", "config.yaml"}


@pytest.mark.parametrize("kind", ["intact", "truncated", "padded buffer", "edited", "not utf-8"])
def test_resume_changes_only_the_runs_own_outputs(runs, tmp_path, kind):
    """Resume writes its run folder: only the logs, config.yaml, summary.json and new checkpoints change, and the
    checkpoint it resumed from stays byte for byte until pruned. A damaged run is refused before any write."""
    copy = tmp_path / "run"
    shutil.copytree(runs.dqn, copy)
    damage_run(copy, kind)
    resumed_from = _newest(copy)
    before = fingerprint(copy)
    if kind != "intact":
        with pytest.raises(UserError) as err:
            run_config([*DQN, "resume=true", "train.frames=768"], copy)
        assert "\n" not in str(err.value) and fingerprint(copy) == before, str(err.value)
        return
    run_config([*DQN, "resume=true", "train.frames=768"], copy)
    after = fingerprint(copy)
    changed = {name for name in before.keys() | after.keys() if before.get(name) != after.get(name)}
    others = {name for name in changed if name not in RUN_OUTPUTS and not name.startswith("checkpoints/")}
    assert not others, others
    kept = str(resumed_from.relative_to(copy))
    assert _newest(copy).name == "ckpt_000000000768" and resumed_from.is_dir()  # keep=2: 512 and 768 stay
    assert {n: h for n, h in after.items() if n.startswith(kept)} == {
        n: h for n, h in before.items() if n.startswith(kept)
    }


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
    for field in info["arrays"]:  # only the filled rows are on disk (one chunk of this small buffer), pixels as uint8
        row = torch.empty(field["shape"][1:], dtype=getattr(torch, field["dtype"]))
        (chunk,) = field["files"]
        assert (path / ckpt.BUFFERS / "replay" / chunk).stat().st_size == length * row.numel() * row.element_size()
    assert {tuple(f["key"]): f["dtype"] for f in info["arrays"]}[("observation",)] == "uint8"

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
    # each field's (one) chunk file, named in buffer.json
    obs = next(i for i, f in enumerate(info["arrays"]) if f.get("key") == ["observation"])
    done = next(i for i, f in enumerate(info["arrays"]) if f.get("key") == ["next", "done"])
    obs_file, done_file = (folder / info["arrays"][i]["files"][0] for i in (obs, done))
    if kind == "truncated field":
        data = obs_file.read_bytes()
        obs_file.write_bytes(data[:-1])
    elif kind == "wrong dtype":  # the same bytes read as int8
        info["arrays"][obs]["dtype"] = "int8"
    elif kind == "wrong shape":  # the same bytes, another row shape
        info["arrays"][obs]["shape"] = [info["length"], 4, 3, 4]
    elif kind == "impossible cursor":
        info["cursor"] = info["length"] - 1
    elif kind == "other capacity":
        info["capacity"] = CAPACITY + 1
    elif kind == "not booleans":
        raw = bytearray(done_file.read_bytes())
        raw[0] = 7
        done_file.write_bytes(bytes(raw))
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
