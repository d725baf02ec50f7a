"""Replay buffers in checkpoints: written in immutable chunks, so a checkpoint writes what changed since the last.

Format 2 (written), in checkpoints/ckpt_<frames>/buffers/<name>/:
    buffer.json                  capacity, length, write cursor, write count, the storage kind, and each
                                 array's name, key, shape, dtype, rows per chunk and chunk files
    <array>.<chunk>.<gen>.bin    rows [chunk * rows per chunk, ...) of one array, raw bytes; <gen> is the write
                                 count (or the frame count of a frame pool) when it was written
    sampler.pt                   only for a stateful sampler or a buffer's own generator (torch.load weights_only)
Arrays are a buffer's fields ("field<i>", each a key of its TensorDict) and, for a FrameStackStorage
(unified/algorithms/frame_storage.py), its frame pool ("frames"), each row's pool slots ("frame_refs") and its
streams' open stacks ("frame_windows"). Chunks are a power of two rows, about CHUNK_BYTES each. A chunk file is
never written again once it exists: the next checkpoint of the run writes only the chunks holding rows (or pool
slots) written since, and hard-links the others from the previous checkpoint folder (a copy where links fail),
so every ckpt_* folder is whole on its own and pruning one needs no reference count.

Format 1 (read, never written): buffer.json + <i>.bin, each field's filled rows in one file (the checkpoints of
unified before format 2; tests/fixtures/checkpoint_v1). A run resumed from one continues in format 2.

Everything is checked before a buffer is filled: sizes against buffer.json before a file is mapped, dtypes, the
cursor against the length and capacity, bool fields' values, pool slots within the pool; a missing, truncated,
padded or tampered file is one line. Files being read are opened read-only or copy-on-write (np.memmap "c").
"""

from __future__ import annotations

import errno
import json
import math
import os
import re
import shutil
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional

import numpy as np
import torch

from unified.common.durable_io import fsync_path, torch_save
from unified.common.errors import UserError
from unified.common.safe_io import read_json

BUFFER_INFO = "buffer.json"
SAMPLER_STATE = "sampler.pt"
BUFFER_FORMAT = "unified-replay-buffer"
BUFFER_VERSION = 2  # written by this code
READABLE_VERSIONS = (1, 2)
CHUNK_BYTES = 4 << 20  # a chunk file's size to aim for: rows written since the last checkpoint plus about this
MAX_CHUNKS = 1024  # chunks per array at most (bigger chunks for bigger arrays)
IO_BYTES = 64 << 20  # rows copied off the device and written this many bytes at a time
_ARRAY = re.compile(r"field[0-9]{1,4}|frames|frame_refs|frame_windows")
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
FIX = "resume from an intact checkpoint or start a new run"


@dataclass(frozen=True)
class Saved:
    """What a buffer's last checkpoint of this run holds: its folder, its arrays' description (buffer.json's
    "arrays": chunk files by name) and the counters then."""

    folder: Path
    arrays: list
    write_count: int
    frames_written: int


_SAVED: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()  # buffer -> Saved, for the next checkpoint


def remember(buffer, folder: Path, saved: Optional[Saved]) -> None:
    """`buffer`'s newest complete checkpoint is in `folder` (after the checkpoint's rename): the next one links
    the chunks unchanged since."""
    if saved is not None:
        _SAVED[buffer] = Saved(Path(folder), saved.arrays, saved.write_count, saved.frames_written)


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


def _frame_storage(storage) -> bool:
    from unified.algorithms.frame_storage import FrameStackStorage

    return isinstance(storage, FrameStackStorage)


def chunk_rows(row_bytes: int, rows: int) -> int:
    """Rows per chunk: a power of two, about CHUNK_BYTES of rows, no more than MAX_CHUNKS chunks of `rows`."""
    by_bytes = 1 << max(0, (CHUNK_BYTES // max(1, row_bytes)).bit_length() - 1)
    by_count = 1 << max(0, math.ceil(rows / MAX_CHUNKS) - 1).bit_length()
    return max(by_bytes, by_count, 1)


def _dtype_name(dtype: torch.dtype) -> str:
    return str(dtype).replace("torch.", "")


# ---------------------------------------------------------------------------- writing
@dataclass
class _Array:
    name: str
    key: Optional[tuple]
    tensor: torch.Tensor  # its saved rows are tensor[:rows]
    rows: int
    changed: Optional[set]  # chunk indices written since the previous checkpoint; None: all
    extent: int = 0  # the rows it can grow to (capacity, pool size): chunks are sized from it, so they keep their size
    group_row_bytes: int = 0  # a row's bytes over all per-row arrays: they share chunk boundaries, so a small
    # field is not one whole-buffer chunk rewritten at every checkpoint


def _row_chunks(before: Optional[int], now: int, capacity: int, per_chunk: int) -> Optional[set]:
    """Chunks of a row array holding rows written between write counts `before` and `now` (None: all)."""
    if before is None or now < before or now - before >= capacity:
        return None
    start, count = before % capacity, now - before
    ranges = [(start, min(start + count, capacity))]
    if start + count > capacity:  # wrapped round
        ranges.append((0, start + count - capacity))
    return {c for a, b in ranges if b > a for c in range(a // per_chunk, (b - 1) // per_chunk + 1)}


def _arrays(buffer, saved: Optional[Saved]) -> tuple[list[_Array], dict]:
    from tensordict import is_tensor_collection

    storage, writer = _parts(buffer)
    length, capacity, writes = len(storage), int(storage.max_size), int(writer._write_count)
    before = None if saved is None else saved.write_count
    arrays = []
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
            key = (key,) if isinstance(key, str) else tuple(key)
            arrays.append(_Array(f"field{i}", key, value.detach(), length, None, capacity))
    extra = {"storage": "tensor"}
    if _frame_storage(storage):
        extra = {
            "storage": "frame_stack",
            "frame_stack": storage.frame_stack,
            "slots_used": storage.slots_used,
            "frames_written": storage.frames_written,
        }
        if length:
            arrays.append(_Array("frame_refs", None, storage.refs, length, None, capacity))
            arrays.append(_Array("frames", None, storage.frames, storage.slots_used, None, len(storage.frames)))
            windows = storage.windows
            arrays.append(
                _Array(
                    "frame_windows",
                    None,
                    windows if windows is not None else storage.refs[:0, : storage.frame_stack],
                    0 if windows is None else windows.shape[0],
                    None,
                )
            )
    per_row = [a for a in arrays if a.name.startswith("field") or a.name == "frame_refs"]
    for array in per_row:
        array.group_row_bytes = sum(_row_bytes(a) for a in per_row)
    for array in arrays:
        per = _per_chunk(array)
        if array.name == "frames":
            if saved is not None:
                stamps = storage.slot_written[: array.rows]
                padded = torch.nn.functional.pad(stamps, (0, -len(stamps) % per))
                array.changed = set((padded.view(-1, per).amax(1) > saved.frames_written).nonzero().view(-1).tolist())
        elif array.name != "frame_windows":
            array.changed = _row_chunks(before, writes, capacity, per)
    return arrays, extra


def _row_bytes(array: _Array) -> int:
    return math.prod(array.tensor.shape[1:]) * array.tensor.element_size()


def _per_chunk(array: _Array) -> int:
    return chunk_rows(array.group_row_bytes or _row_bytes(array), max(array.rows, array.extent))


def _link_or_copy(source: Path, target: Path) -> None:
    try:
        os.link(source, target)
    except OSError as err:  # another file system, or links not allowed there: the same bytes, copied
        if err.errno not in (errno.EXDEV, errno.EPERM, errno.EMLINK, errno.ENOTSUP, errno.EACCES):
            raise
        shutil.copyfile(source, target)
        fsync_path(target)


def _write_rows(rows: torch.Tensor, path: Path) -> None:
    with open(path, "xb") as fh:  # a new file, never an existing one
        if rows.numel():
            step = max(1, IO_BYTES // max(1, rows[0].numel() * rows.element_size()))
            for start in range(0, rows.shape[0], step):
                part = rows[start : start + step].cpu().contiguous()
                part.reshape(-1).view(torch.uint8).numpy().tofile(fh)
        fh.flush()
        os.fsync(fh.fileno())


def _previous(buffer, folder: Path) -> tuple[Optional[Saved], dict]:
    """The buffer's last checkpoint of this run, if it is still there as it was written; its arrays by name."""
    saved = _SAVED.get(buffer)
    if saved is None:
        return None, {}
    # links only within the run's own checkpoints/: a checkpoint of another folder is never linked to (its inodes)
    if _checkpoints_root(saved.folder) != _checkpoints_root(folder):
        return None, {}
    try:
        info = json.loads((saved.folder / BUFFER_INFO).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None, {}
    # the folder as this run wrote it (not a checkpoint put in its place since): the same counters and chunk files
    if (
        not isinstance(info, dict)
        or info.get("version") != BUFFER_VERSION
        or info.get("write_count") != saved.write_count
        or info.get("arrays") != saved.arrays
    ):
        return None, {}
    return saved, {a["name"]: a for a in saved.arrays}


def _checkpoints_root(buffer_folder: Path) -> Path:
    """checkpoints/ of a buffers/<name> folder inside a (temporary or final) checkpoint folder."""
    return Path(os.path.realpath(buffer_folder)).parent.parent.parent


def save_buffer(buffer, folder: Path, extra_state: Optional[dict] = None) -> Saved:
    """Writes `buffer` into `folder` (new): the chunks changed since its last checkpoint of this run, the others
    linked from there; returns what to `remember` once the checkpoint is complete."""
    storage, writer = _parts(buffer)
    folder.mkdir(parents=True)
    saved, before = _previous(buffer, folder)
    arrays, extra = _arrays(buffer, saved)
    writes = int(writer._write_count)
    described = []
    for array in arrays:
        per = _per_chunk(array)
        row_bytes = math.prod(array.tensor.shape[1:]) * array.tensor.element_size()
        old = before.get(array.name)
        same_layout = (
            old is not None
            and old.get("chunk_rows") == per
            and old.get("dtype") == _dtype_name(array.tensor.dtype)
            and list(old.get("shape", [None])[1:]) == list(array.tensor.shape[1:])
            and old.get("key") == (list(array.key) if array.key else None)
            and isinstance(old.get("files"), list)
        )
        files = []
        for c in range(math.ceil(array.rows / per)):
            start, stop = c * per, min((c + 1) * per, array.rows)
            if same_layout and array.changed is not None and c not in array.changed and c < len(old["files"]):
                name = old["files"][c]
                source = saved.folder / str(name)
                if (
                    isinstance(name, str)
                    and _chunk_name_ok(name, array.name, c)
                    and source.is_file()
                    and source.stat().st_size == (stop - start) * row_bytes
                ):
                    _link_or_copy(source, folder / name)
                    files.append(name)
                    continue
            gen = extra["frames_written"] if array.name == "frames" else writes
            name = f"{array.name}.{c}.{gen}.bin"
            _write_rows(array.tensor[start:stop].detach(), folder / name)
            files.append(name)
        described.append(
            {
                "name": array.name,
                **({"key": list(array.key)} if array.key else {}),
                "shape": [array.rows, *array.tensor.shape[1:]],
                "dtype": _dtype_name(array.tensor.dtype),
                "chunk_rows": per,
                "files": files,
            }
        )
    info = {
        "format": BUFFER_FORMAT,
        "version": BUFFER_VERSION,
        "capacity": int(storage.max_size),
        "length": len(storage),
        "cursor": int(writer._cursor),
        "write_count": writes,
        **extra,
        "arrays": described,
    }
    if extra_state is not None:
        torch_save(extra_state, folder / SAMPLER_STATE)
        info["sampler_state"] = True
    _write_json(folder / BUFFER_INFO, info)
    fsync_path(folder)
    return Saved(folder, described, writes, int(extra.get("frames_written", 0)))


def _write_json(path: Path, data) -> None:
    with open(path, "w") as fh:
        fh.write(json.dumps(data, indent=1))
        fh.flush()
        os.fsync(fh.fileno())


def _chunk_name_ok(name: str, array: str, chunk: int) -> bool:
    """A chunk file's name is <array>.<chunk>.<gen>.bin for its own array and chunk: nothing else is opened."""
    return re.fullmatch(rf"{re.escape(array)}\.{chunk}\.[0-9]{{1,20}}\.bin", name) is not None


# ---------------------------------------------------------------------------- reading
def read_buffer(folder: Path, ckpt: Path, name: str, buffer, expect: Mapping[str, tuple]):
    """Reads and checks one saved buffer; returns what `fill` puts into `buffer` (nothing is filled here)."""
    storage, _ = _parts(buffer)
    where = f"checkpoint {ckpt}: buffers/{name}"

    def bad(problem: str):
        return UserError(f"{where}: {problem}; {FIX}")

    if not folder.is_dir():
        raise bad("is missing (this run keeps that replay buffer)")
    info = read_json(folder / BUFFER_INFO, FIX)
    version = info.get("version") if isinstance(info, dict) else None
    if isinstance(info, dict) and info.get("format") == BUFFER_FORMAT and type(version) is int:
        if version > BUFFER_VERSION:
            raise UserError(
                f"{where}: {BUFFER_INFO} has replay-buffer format version {version}, newer than this unified "
                f"reads ({BUFFER_VERSION}); upgrade unified (pip install -U unified) to resume it"
            )
    if not isinstance(info, dict) or info.get("format") != BUFFER_FORMAT or version not in READABLE_VERSIONS:
        raise bad(f"{BUFFER_INFO} is not a unified replay-buffer description (format {BUFFER_FORMAT})")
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
    if version == 1:
        tensors, frames = _read_v1(folder, info, length, bad), None
    else:
        tensors, frames = _read_v2(folder, info, length, storage, bad)
    _check_expected(tensors, frames, length, expect, bad)
    extra = None
    if info.get("sampler_state") is True:
        try:
            # tensors and plain values only
            extra = torch.load(folder / SAMPLER_STATE, map_location="cpu", weights_only=True)
            if not isinstance(extra, dict) or not isinstance(extra.get("sampler"), dict):
                raise ValueError("not a sampler state")
        except Exception as err:  # torch raises many types for a corrupt or hostile file
            raise bad(f"{SAMPLER_STATE} is corrupt ({type(err).__name__})") from None
    saved = None
    if version == BUFFER_VERSION:  # checked above: the next checkpoint may link these chunks
        saved = Saved(folder, info["arrays"], writes, frames["written"] if frames else 0)
    return length, cursor, writes, tensors, frames, extra, where, saved


def _valid_key(key) -> bool:
    return isinstance(key, list) and key and all(isinstance(p, str) and p and len(p) <= 200 for p in key)


def _valid_shape(shape) -> bool:
    return isinstance(shape, list) and shape and all(type(d) is int and 0 <= d < 2**40 for d in shape)


def _read_v1(folder: Path, info: dict, length: int, bad) -> dict:
    """Format 1: buffer.json + <i>.bin, each field's filled rows in one file."""
    fields = info.get("fields")
    if not isinstance(fields, list) or (length > 0) != bool(fields):
        raise bad(f"{BUFFER_INFO}: fields must list the saved fields (none for an empty buffer)")
    tensors, seen = {}, set()
    for i, field in enumerate(fields):
        ok = (
            isinstance(field, dict)
            and _valid_key(field.get("key"))
            and _valid_shape(field.get("shape"))
            and field.get("dtype") in _DTYPES
        )
        if not ok:
            raise bad(f"{BUFFER_INFO}: field {i} is not a key, shape and dtype")
        key, shape, dtype = tuple(field["key"]), field["shape"], _DTYPES[field["dtype"]]
        label = "/".join(key)
        if key in seen or shape[0] != length:
            raise bad(f"{BUFFER_INFO}: field {label} is listed twice or has {shape[0]} rows, not {length}")
        seen.add(key)
        tensors[key] = _map(folder / f"{i}.bin", f"{i}.bin (field {label})", shape, dtype, bad)
    return tensors


def _map(file: Path, label: str, shape: list, dtype: torch.dtype, bad) -> torch.Tensor:
    """The rows of one file, mapped copy-on-write after its size is checked (never written, never extended)."""
    size = math.prod(shape) * torch.empty((), dtype=dtype).element_size()
    if file.is_symlink() or not file.is_file():
        raise bad(f"{label} is missing")
    if file.stat().st_size != size:
        raise bad(f"{label} has {file.stat().st_size} bytes, {size} expected: it is truncated or damaged")
    try:  # mapped, not read into memory: the rows are copied once, into the buffer's storage
        raw = np.memmap(file, dtype=np.uint8, mode="c", shape=(size,)) if size else np.zeros(0, dtype=np.uint8)
    except (OSError, ValueError):  # e.g. shorter than it was a moment ago
        raise bad(f"{label} changed while it was read") from None
    if dtype == torch.bool and raw.size and raw.max() > 1:
        raise bad(f"{label} holds values other than true/false: it is damaged")
    return torch.from_numpy(raw).view(dtype).reshape(shape)


def _read_v2(folder: Path, info: dict, length: int, storage, bad):
    kind = info.get("storage")
    frame_kind = _frame_storage(storage)
    if kind not in ("tensor", "frame_stack"):
        raise bad(f"{BUFFER_INFO}: storage must be tensor or frame_stack, not {kind!r}"[:300])
    if (kind == "frame_stack") != frame_kind:
        have = "one frame-stack" if kind == "frame_stack" else "a plain"
        want = "a frame-stack one" if frame_kind else "a plain one"
        raise bad(f"holds {have} buffer, this run keeps {want} (another env.frame_stack or observation type)")
    arrays = info.get("arrays")
    if not isinstance(arrays, list) or (length > 0) != bool(arrays):
        raise bad(f"{BUFFER_INFO}: arrays must list the saved arrays (none for an empty buffer)")
    tensors, others, seen_keys, seen_names = {}, {}, set(), set()
    for i, array in enumerate(arrays):
        ok = (
            isinstance(array, dict)
            and isinstance(array.get("name"), str)
            and _ARRAY.fullmatch(array["name"])
            and array["name"] not in seen_names
            and _valid_shape(array.get("shape"))
            and array.get("dtype") in _DTYPES
            and type(array.get("chunk_rows")) is int
            and array["chunk_rows"] >= 1
            and array["chunk_rows"] & (array["chunk_rows"] - 1) == 0
            and isinstance(array.get("files"), list)
            and len(array["files"]) == math.ceil(array["shape"][0] / array["chunk_rows"])
            and (_valid_key(array.get("key")) if array["name"].startswith("field") else "key" not in array)
        )
        if not ok:
            raise bad(f"{BUFFER_INFO}: array {i} is not a name, shape, dtype, rows per chunk and its chunk files")
        name, shape, dtype, per = array["name"], array["shape"], _DTYPES[array["dtype"]], array["chunk_rows"]
        seen_names.add(name)
        out = torch.empty(shape, dtype=dtype)
        for c, file in enumerate(array["files"]):
            if not isinstance(file, str) or not _chunk_name_ok(file, name, c):
                raise bad(f"{BUFFER_INFO}: array {name} names chunk {c} {str(file)[:80]!r}, not {name}.{c}.<n>.bin")
            start, stop = c * per, min((c + 1) * per, shape[0])
            out[start:stop] = _map(folder / file, f"{file} (array {name})", [stop - start, *shape[1:]], dtype, bad)
        if name.startswith("field"):
            key = tuple(array["key"])
            if key in seen_keys or shape[0] != length:
                raise bad(f"{BUFFER_INFO}: field {'/'.join(key)} is listed twice or has {shape[0]} rows, not {length}")
            seen_keys.add(key)
            tensors[key] = out
        else:
            others[name] = out
    if not frame_kind or not length:
        if others:
            raise bad(f"{BUFFER_INFO}: arrays {', '.join(sorted(others))} belong to a frame-stack buffer")
        return tensors, None
    return tensors, _frame_arrays(info, others, length, storage, bad)


def _frame_arrays(info: dict, arrays: dict, length: int, storage, bad) -> dict:
    """The frame pool, each row's slots and the streams' open stacks, checked against each other."""
    k, used, written = info.get("frame_stack"), info.get("slots_used"), info.get("frames_written")
    if k != storage.frame_stack:
        raise bad(f"holds stacks of {k!r} frames, this run stacks {storage.frame_stack}"[:300])
    if type(used) is not int or type(written) is not int or not 0 < used <= written:
        raise bad(f"{BUFFER_INFO}: slots_used {used!r} and frames_written {written!r} are not counts of a pool"[:300])
    missing = [n for n in ("frames", "frame_refs", "frame_windows") if n not in arrays]
    if missing:
        raise bad(f"{BUFFER_INFO}: arrays {', '.join(missing)} are missing")
    frames, refs, windows = arrays["frames"], arrays["frame_refs"], arrays["frame_windows"]
    if frames.ndim != 4 or frames.shape[0] != used:
        raise bad(f"frames are {list(frames.shape)}, not {used} frames [C, H, W]")
    if refs.dtype != torch.long or list(refs.shape) != [length, 2 * k]:
        raise bad(f"frame_refs are {_dtype_name(refs.dtype)}{list(refs.shape)}, not int64[{length}, {2 * k}]")
    if ((refs < 0) | (refs >= used)).any():
        raise bad("frame_refs name frames outside the pool: they are damaged")
    if windows.dtype != torch.long or windows.ndim != 2 or windows.shape[1] != k:
        raise bad(f"frame_windows are {_dtype_name(windows.dtype)}{list(windows.shape)}, not int64[streams, {k}]")
    valid = (windows >= 0) & (windows < used)
    if not (valid.all(1) | (windows == -1).all(1)).all():
        raise bad("frame_windows name frames outside the pool: they are damaged")
    return {"frames": frames, "refs": refs, "windows": windows if windows.shape[0] else None, "written": written}


def _check_expected(tensors: dict, frames: Optional[dict], length: int, expect: Mapping[str, tuple], bad) -> None:
    labels = {"/".join(key): value for key, value in tensors.items()}
    if frames is not None:  # the two observations are stacks of the pool's frames
        pool = frames["frames"]
        k = frames["refs"].shape[1] // 2
        stacked = torch.empty((0, k * pool.shape[1], *pool.shape[2:]), dtype=pool.dtype)
        labels.setdefault("observation", stacked)
        labels.setdefault("next/observation", stacked)
    for label, (row_shape, dtype) in expect.items():
        have = labels.get(label)
        if length and (have is None or tuple(have.shape[1:]) != tuple(row_shape) or have.dtype != dtype):
            text = f"{_dtype_name(have.dtype)}{list(have.shape[1:])}" if have is not None else "missing"
            raise bad(f"field {label} is {text}, this run's is {_dtype_name(dtype)}{list(row_shape)}")


def fill(buffer, length, cursor, writes, tensors, frames, extra, where, saved) -> None:
    """Puts what `read_buffer` returned into `buffer` (a fresh, empty one)."""
    from tensordict import TensorDict
    from torchrl.data import LazyTensorStorage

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
        index = torch.arange(length, device=td.device)
        try:
            if frames is not None:  # the rows' other fields as TorchRL's storage keeps them, then the pool
                LazyTensorStorage.set(storage, index, td, set_cursor=False)
                storage.load_frames(frames["frames"], frames["refs"], frames["windows"], frames["written"])
            else:  # allocates the capacity, as the first extend did (a frame-stack storage: its pool from the rows)
                storage.set(index, td, set_cursor=False)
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
    if saved is not None:
        remember(buffer, saved.folder, saved)
