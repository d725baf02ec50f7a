"""Checkpoints: written atomically, loaded without executing code from the file.

Layout in a run folder:
    checkpoints/ckpt_<frames>/meta.json   what it is (env, algorithm, network, shapes, frames)
    checkpoints/ckpt_<frames>/state.pt    tensors and plain values only (torch.load weights_only)
    checkpoints/ckpt_<frames>/buffers/<name>/buffer.json   a replay buffer: capacity, length, write
                                          cursor, write count, and each field's key, shape, dtype
    checkpoints/ckpt_<frames>/buffers/<name>/<i>.bin       field i's FILLED rows only, raw bytes
                                          (pixels stay uint8); sampler.pt only for a stateful sampler
    checkpoints/latest                    the name of the newest complete checkpoint
A checkpoint is built in a temporary folder and renamed into place, then `latest` is replaced
with os.replace: a kill at any moment leaves the previous checkpoint whole.

Nothing in a checkpoint is unpickled: state.pt and sampler.pt go through torch.load(weights_only=True),
buffer fields are raw arrays whose sizes are checked against buffer.json before they are read
(TorchRL's own `ReplayBuffer.loads` unpickles a prefetch file and would dump the whole
preallocated storage). Restoring a buffer is exact: the same rows, length, cursor and write count,
so later `extend` and `sample` calls (under the same RNG state) give what the saved buffer would.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

from unified.common.errors import UserError
from unified.common.safe_io import read_json
from unified.envs.base import env_state, env_state_exact, load_env_state
from unified.loop.state import tensordict_from_items, tensordict_items

LATEST = "latest"
BUFFERS = "buffers"  # a checkpoint's replay buffers, one folder per name
OLD_BUFFER = "buffer"  # TorchRL's dump, written before buffers/: no longer read (it unpickles)
BUFFER_INFO = "buffer.json"
SAMPLER_STATE = "sampler.pt"
BUFFER_FORMAT, BUFFER_VERSION = "unified-replay-buffer", 1
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")  # a buffer's name is a folder name
_CKPT_NAME = re.compile(r"ckpt_[0-9]{1,20}")
_DTYPES = {
    name: getattr(torch, name)
    for name in (
        "bool",
        "uint8",
        "int8",
        "int16",
        "int32",
        "int64",
        "float16",
        "bfloat16",
        "float32",
        "float64",
        "complex64",
        "complex128",
    )
}


def save_checkpoint(run_dir: Path, frames: int, meta: dict, state: dict, replay_buffers=None, keep: int = 2) -> Path:
    """Writes checkpoints/ckpt_<frames>; `replay_buffers`: {name: ReplayBuffer} (or one buffer, saved as "replay")."""
    buffers = named_buffers(replay_buffers)
    root = Path(run_dir) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    name = f"ckpt_{frames:012d}"
    final = root / name
    tmp = root / f".{name}.tmp{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    latest_tmp = root / f".{LATEST}.tmp{os.getpid()}"
    try:
        _write_file(tmp / "meta.json", json.dumps({**meta, "frames": frames}, indent=2))
        _torch_save(state, tmp / "state.pt")
        fsync_path(tmp / "state.pt")
        for buffer_name, buffer in buffers.items():
            save_replay_buffer(buffer, tmp / BUFFERS / buffer_name)
        fsync_path(tmp)
        if final.exists():  # same frame count saved twice (e.g. end of a resumed run): replace it
            shutil.rmtree(final)
        os.replace(tmp, final)
        latest_tmp.write_text(name)
        os.replace(latest_tmp, root / LATEST)
    except (
        BaseException
    ):  # a full disk, an error: no half-written checkpoint stays behind; `latest` names the last whole one
        shutil.rmtree(tmp, ignore_errors=True)
        latest_tmp.unlink(missing_ok=True)
        raise
    fsync_path(root)
    _prune(root, keep, newest=name)
    return final


def _torch_save(obj, path: Path) -> None:
    """torch.save through a Python file, so that a full disk raises OSError(ENOSPC) naming `path`: torch's
    zip writer turns the file's OSError into an opaque RuntimeError ("enforce fail at inline_container.cc"),
    which keeps the OSError as its context; that OSError is raised instead."""
    with open(path, "wb") as fh:
        try:
            torch.save(obj, fh)
        except RuntimeError as err:
            cause = _os_error_inside(err)
            if cause is None:
                raise
            raise OSError(cause.errno, cause.strerror, str(path)) from None


def _os_error_inside(err: BaseException) -> Optional[OSError]:
    """The OSError an exception was raised while handling (its __cause__ / __context__ chain), if any."""
    seen = set()
    while err is not None and id(err) not in seen:
        if isinstance(err, OSError) and err.errno is not None:
            return err
        seen.add(id(err))
        err = err.__cause__ or err.__context__
    return None


def fsync_path(path: Path) -> None:
    """Flushes a file's or a folder's entries to disk (atomic writes: before and after the rename)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_file(path: Path, text: str) -> None:
    with open(path, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())


def _prune(root: Path, keep: int, newest: str) -> None:
    complete = sorted(p for p in root.glob("ckpt_*") if p.is_dir())
    for old in complete[: max(0, len(complete) - max(keep, 1))]:
        if old.name != newest:
            shutil.rmtree(old, ignore_errors=True)


def find_checkpoint(path: str | Path) -> Path:
    """A checkpoint folder, or the newest checkpoint of a run folder."""
    p = Path(path).expanduser()
    if (p / "meta.json").is_file():
        return p
    latest = p / "checkpoints" / LATEST
    if latest.is_file():
        try:
            name = latest.read_text(encoding="utf-8").strip()
        except (OSError, UnicodeDecodeError) as err:
            raise UserError(
                f"checkpoint.load={path}: {latest} is unreadable ({type(err).__name__}); "
                "pass one of its checkpoints/ckpt_* folders"
            ) from None
        if not _CKPT_NAME.fullmatch(name):  # only a sibling ckpt_* folder: no path from the file is followed
            raise UserError(
                f"checkpoint.load={path}: {latest} does not name a checkpoint (ckpt_<frames>); "
                "pass one of its checkpoints/ckpt_* folders"
            )
        ckpt = p / "checkpoints" / name
        if (ckpt / "meta.json").is_file():
            return ckpt
    if not p.exists():
        raise UserError(
            f"checkpoint.load={path}: no such file or folder; "
            "pass a run folder or one of its checkpoints/ckpt_* folders"
        )
    raise UserError(
        f"checkpoint.load={path}: no checkpoint there; "
        "pass a run folder that holds checkpoints/, or a checkpoints/ckpt_* folder"
    )


def read_checkpoint(ckpt: Path) -> tuple[dict, dict]:
    """(meta, state) of a checkpoint folder; a damaged one is a user mistake, not a traceback."""
    meta = read_json(ckpt / "meta.json", "pass an intact checkpoint")
    if not isinstance(meta, dict):
        raise UserError(
            f"checkpoint {ckpt}: meta.json holds no checkpoint description (a JSON {type(meta).__name__}); "
            "pass an intact checkpoint"
        )
    try:
        # weights_only: only tensors and plain containers are unpickled; no code from the file runs. torch warns
        # about a raw pickle's protocol before refusing it: only the one line below is for the user
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            state = torch.load(ckpt / "state.pt", map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a corrupt or hostile file
        raise UserError(
            f"checkpoint {ckpt}: state.pt is corrupt or not a unified checkpoint ({type(err).__name__}); "
            "pass an intact checkpoint"
        ) from None
    if not isinstance(state, dict):
        raise UserError(
            f"checkpoint {ckpt}: state.pt is not a unified checkpoint (it holds a {type(state).__name__}); "
            "pass an intact checkpoint"
        )
    return meta, state


def check_compatible(meta: dict, expected: dict, source: Any) -> None:
    """Refuses a checkpoint made for another env, algorithm, network or shape."""
    for key, want in expected.items():
        have = meta.get(key)
        if have != want:
            hint = " ".join(f"{k}={meta.get(k)}" for k in ("env", "algo", "network") if meta.get(k) is not None)
            raise UserError(
                f"checkpoint {source} was made with {key}={have}, this run has {key}={want}; "
                f"run with {hint} or load another checkpoint"
            )


# ---------------------------------------------------------------------------- replay buffers
def named_buffers(replay_buffers) -> dict:
    """{name: buffer} of a mapping (None values dropped) or of a single buffer (named "replay")."""
    if replay_buffers is None:
        return {}
    items = dict(replay_buffers) if isinstance(replay_buffers, Mapping) else {"replay": replay_buffers}
    items = {name: rb for name, rb in items.items() if rb is not None}
    for name in items:
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise ValueError(f"replay buffer name {name!r}: use letters, digits, '_', '.', '-' (it names a folder)")
    return items


def run_buffers(replay_buffer, algorithm_buffers: Optional[Mapping] = None) -> dict:
    """The buffers a run's checkpoint keeps: the experiment's ("replay", None for on-policy runs)
    and those the algorithm keeps itself ("algo.<name>", from Algorithm.replay_buffers())."""
    return named_buffers({"replay": replay_buffer, **{f"algo.{k}": v for k, v in (algorithm_buffers or {}).items()}})


def _parts(buffer):
    """(storage, writer) of a buffer this module can save exactly; TypeError for any other."""
    from torchrl.data.replay_buffers.storages import TensorStorage
    from torchrl.data.replay_buffers.writers import RoundRobinWriter

    storage, writer = buffer.storage, buffer.writer
    if not isinstance(storage, TensorStorage) or storage.ndim != 1 or not isinstance(writer, RoundRobinWriter):
        raise TypeError(
            f"checkpoints save replay buffers with a 1-d TensorStorage and a RoundRobinWriter, "
            f"not {type(storage).__name__} / {type(writer).__name__}"
        )
    return storage, writer


def save_replay_buffer(buffer, folder: Path) -> None:
    """Writes `buffer`'s filled rows (raw bytes, one file per field), its length, write cursor and
    write count (buffer.json), and its sampler's / generator's state when it has one (sampler.pt)."""
    from tensordict import is_tensor_collection

    storage, writer = _parts(buffer)
    folder.mkdir(parents=True)
    length = len(storage)
    fields = []
    if length:
        data = storage._storage
        if not is_tensor_collection(data):
            raise TypeError(f"checkpoints save replay buffers of TensorDicts, not of {type(data).__name__}")
        for i, (key, value) in enumerate(data.items(include_nested=True, leaves_only=True)):
            if not isinstance(value, torch.Tensor) or is_tensor_collection(value):
                raise TypeError(
                    f"replay buffer field {key!r} holds {type(value).__name__}: "
                    "only tensors can be saved without pickle"
                )
            rows = value[:length].detach()
            _write_rows(rows, folder / f"{i}.bin")
            fields.append(
                {
                    "key": [key] if isinstance(key, str) else list(key),
                    "shape": list(rows.shape),
                    "dtype": str(rows.dtype).replace("torch.", ""),
                }
            )
    info = {
        "format": BUFFER_FORMAT,
        "version": BUFFER_VERSION,
        "capacity": int(storage.max_size),
        "length": int(length),
        "cursor": int(writer._cursor),
        "write_count": int(writer._write_count),
        "fields": fields,
    }
    sampler_state = buffer.sampler.state_dict()
    rng = getattr(buffer, "_rng", None)
    if sampler_state or rng is not None:
        extra = {"sampler": sampler_state, "rng": None if rng is None else (rng.get_state(), str(rng.device))}
        _torch_save(extra, folder / SAMPLER_STATE)
        fsync_path(folder / SAMPLER_STATE)
        info["sampler_state"] = True
    _write_file(folder / BUFFER_INFO, json.dumps(info, indent=2))
    fsync_path(folder)
    fsync_path(folder.parent)


CHUNK_ROWS_BYTES = 64 << 20  # rows copied off the device and written this many bytes at a time


def _write_rows(rows: torch.Tensor, path: Path) -> None:
    with open(path, "wb") as fh:
        if rows.numel():
            step = max(1, CHUNK_ROWS_BYTES // max(1, rows[0].numel() * rows.element_size()))
            for start in range(0, rows.shape[0], step):
                chunk = rows[start : start + step].cpu().contiguous()
                chunk.reshape(-1).view(torch.uint8).numpy().tofile(fh)
        fh.flush()
        os.fsync(fh.fileno())


def load_replay_buffer(ckpt: Path, replay_buffers, expect: Optional[Mapping[str, tuple]] = None) -> dict[str, int]:
    """Restores each named buffer (a fresh, empty one of the saved capacity) from checkpoint `ckpt`;
    returns {name: length}. `expect`: {"observation": (row shape, dtype), "next/observation": ...}
    fields whose shape and dtype the saved rows must have. Every buffer is read and checked before
    any is filled: a missing, truncated, tampered or mismatched one is a UserError (one line)."""
    buffers = named_buffers(replay_buffers)
    if not buffers:
        return {}
    root = Path(ckpt) / BUFFERS
    if not root.is_dir():
        if (Path(ckpt) / OLD_BUFFER).exists():
            raise UserError(
                f"checkpoint {ckpt} keeps its replay buffer in TorchRL's old format, which is not read because "
                "loading it unpickles code; start a new run, or start one from this policy with checkpoint.load=RUN_DIR"
            )
        raise UserError(
            f"checkpoint {ckpt} holds no replay buffers ({BUFFERS}/ is missing), which resuming needs; "
            "resume from an intact checkpoint or start a new run"
        )
    loaded = {name: _read_buffer(root / name, ckpt, name, buffer, expect or {}) for name, buffer in buffers.items()}
    for name, buffer in buffers.items():
        _fill(buffer, *loaded[name])
    return {name: len(buffer) for name, buffer in buffers.items()}


def _read_buffer(folder: Path, ckpt: Path, name: str, buffer, expect: Mapping[str, tuple]):
    storage, _ = _parts(buffer)
    where = f"checkpoint {ckpt}: {BUFFERS}/{name}"
    fix = "resume from an intact checkpoint or start a new run"

    def bad(problem: str):
        return UserError(f"{where}: {problem}; {fix}")

    if not folder.is_dir():
        raise bad("is missing (this run keeps that replay buffer)")
    info = read_json(folder / BUFFER_INFO, fix)
    if not isinstance(info, dict) or info.get("format") != BUFFER_FORMAT or info.get("version") != BUFFER_VERSION:
        raise bad(
            f"{BUFFER_INFO} is not a unified replay-buffer description "
            f"(format {BUFFER_FORMAT} version {BUFFER_VERSION})"
        )
    counts = {}
    for key in ("capacity", "length", "cursor", "write_count"):
        value = info.get(key)
        if type(value) is not int or value < 0:
            raise bad(f"{BUFFER_INFO}: {key} must be a whole number >= 0, not {value!r}"[:300])
        counts[key] = value
    capacity, length, cursor, writes = counts["capacity"], counts["length"], counts["cursor"], counts["write_count"]
    if capacity < 1 or capacity != storage.max_size:
        raise bad(f"holds a buffer of capacity {capacity}, this run's holds {storage.max_size}")
    # a round-robin buffer fills up before it wraps: until full, the cursor is the length
    if (
        length > capacity
        or cursor >= capacity
        or writes < length
        or (length < capacity and cursor != length)
        or writes % capacity != cursor
    ):
        raise bad(
            f"{BUFFER_INFO}: length {length}, cursor {cursor}, write count {writes} "
            f"cannot be a buffer of capacity {capacity}"
        )
    fields = info.get("fields")
    if not isinstance(fields, list) or (length > 0) != bool(fields):
        raise bad(f"{BUFFER_INFO}: fields must list the saved fields (none for an empty buffer)")
    columns, seen = [], set()
    for i, field in enumerate(fields):
        ok = (
            isinstance(field, dict)
            and isinstance(field.get("key"), list)
            and field["key"]
            and all(isinstance(p, str) and p and len(p) <= 200 for p in field["key"])
            and isinstance(field.get("shape"), list)
            and field["shape"]
            and all(type(d) is int and d >= 0 for d in field["shape"])
            and field.get("dtype") in _DTYPES
        )
        if not ok:
            raise bad(f"{BUFFER_INFO}: field {i} is not a key, shape and dtype")
        key, shape, dtype = tuple(field["key"]), field["shape"], _DTYPES[field["dtype"]]
        label = "/".join(key)
        if key in seen or shape[0] != length:
            raise bad(f"{BUFFER_INFO}: field {label} is listed twice or has {shape[0]} rows, not {length}")
        seen.add(key)
        size = math.prod(shape) * torch.empty((), dtype=dtype).element_size()
        file = folder / f"{i}.bin"
        if not file.is_file():
            raise bad(f"{i}.bin (field {label}) is missing")
        if file.stat().st_size != size:
            raise bad(
                f"{i}.bin (field {label}) has {file.stat().st_size} bytes, {size} expected: it is truncated or damaged"
            )
        columns.append((key, label, shape, dtype, file, size))
    for label, (row_shape, dtype) in expect.items():
        match = [c for c in columns if c[1] == label]
        if length and (not match or tuple(match[0][2][1:]) != tuple(row_shape) or match[0][3] != dtype):
            have = f"{str(match[0][3]).replace('torch.', '')}{match[0][2][1:]}" if match else "missing"
            raise bad(f"field {label} is {have}, this run's is {str(dtype).replace('torch.', '')}{list(row_shape)}")
    tensors = {}
    for key, label, shape, dtype, file, size in columns:
        try:  # mapped, not read into memory: the rows are copied once, into the buffer's storage
            raw = np.memmap(file, dtype=np.uint8, mode="c", shape=(size,)) if size else np.zeros(0, dtype=np.uint8)
        except (OSError, ValueError):  # e.g. shorter than it was a moment ago
            raise bad(f"field {label} changed while it was read") from None
        if dtype == torch.bool and raw.size and raw.max() > 1:
            raise bad(f"field {label} holds values other than true/false: it is damaged")
        tensors[key] = torch.from_numpy(raw).view(dtype).reshape(shape)
    extra = None
    if info.get("sampler_state") is True:
        try:
            extra = torch.load(
                folder / SAMPLER_STATE, map_location="cpu", weights_only=True
            )  # tensors and plain values only
            if not isinstance(extra, dict) or not isinstance(extra.get("sampler"), dict):
                raise ValueError("not a sampler state")
        except Exception as err:  # torch raises many types for a corrupt or hostile file
            raise bad(f"{SAMPLER_STATE} is corrupt ({type(err).__name__})") from None
    return length, cursor, writes, tensors, extra, where


def _fill(buffer, length: int, cursor: int, writes: int, tensors: dict, extra: Optional[dict], where: str) -> None:
    from tensordict import TensorDict

    storage, writer = _parts(buffer)
    if storage.initialized and len(storage):
        raise RuntimeError("load_replay_buffer fills a fresh, empty buffer")
    if length:
        td = TensorDict({}, batch_size=[length])
        for key, value in tensors.items():
            td.set(key, value)
        device = getattr(storage, "device", None)
        if device is not None and device != "auto":
            td = td.to(device)
        try:
            storage.set(
                torch.arange(length, device=td.device), td, set_cursor=False
            )  # allocates the capacity, as the first extend did
        except (RuntimeError, ValueError, TypeError) as err:
            raise UserError(
                f"{where}: its fields do not fit this run's buffer ({type(err).__name__}); "
                "resume from an intact checkpoint"
            ) from None
        storage._len = length
        storage._set_last_cursor((cursor - 1) % storage.max_size)
    writer.load_state_dict({"_cursor": cursor, "_write_count": writes})
    if extra is not None:
        try:
            if extra["sampler"]:
                buffer.sampler.load_state_dict(extra["sampler"])
            if extra.get("rng") is not None:
                state, device = extra["rng"]
                rng = torch.Generator(device=device)
                rng.set_state(state)
                buffer.set_rng(rng)
        except Exception as err:  # a sampler state that does not fit this sampler
            raise UserError(
                f"{where}: {SAMPLER_STATE} does not fit this run's sampler ({type(err).__name__}); "
                "resume from an intact checkpoint"
            ) from None


def remove_leftovers(run_dir: Path) -> None:
    """Removes the temporary folders and files of checkpoint writes that a kill interrupted."""
    root = Path(run_dir) / "checkpoints"
    for tmp in root.glob(".*.tmp*"):
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            tmp.unlink(missing_ok=True)


def rollout_state(collector, env) -> dict:
    """The collector's open rollout (its carrier: next observations, recurrent and noise states) and the
    envs' simulator state, so that a resumed run collects exactly what this one would have."""
    return {"carrier": tensordict_items(collector._carrier), "env": env_state(env)}


def load_rollout_state(collector, env, rollout: dict, run_dir: Path) -> tuple[bool, str]:
    """Puts a rollout_state back into a freshly built collector and its env. Returns (exact, reason): an
    env whose simulator state could not be saved is left with the collector's fresh episodes."""
    exact, reason = env_state_exact(rollout["env"])
    if exact:
        try:
            carrier = collector._carrier
            carrier.update(tensordict_from_items(rollout["carrier"], carrier.batch_size, carrier.device))
            load_env_state(env, rollout["env"])
        except (KeyError, TypeError, ValueError, RuntimeError) as err:
            raise UserError(
                f"checkpoint in {run_dir}: its open rollout does not fit this env ({type(err).__name__}: "
                f"{str(err).splitlines()[0] if str(err) else ''}); resume with the run's own code version"
            ) from None
    return exact, reason
