"""Checkpoints: written atomically, loaded without executing code from the file.

Layout in a run folder:
    checkpoints/ckpt_<frames>/meta.json   what it is (env, algorithm, network, shapes, frames)
    checkpoints/ckpt_<frames>/state.pt    tensors and plain values only (torch.load weights_only)
    checkpoints/ckpt_<frames>/buffer/     the replay buffer (TorchRL memmap dump), off-policy only
    checkpoints/latest                    the name of the newest complete checkpoint
A checkpoint is built in a temporary folder and renamed into place, then `latest` is replaced
with os.replace: a kill at any moment leaves the previous checkpoint whole.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any, Optional

import torch

from unified.errors import UserError

LATEST = "latest"


def save_checkpoint(run_dir: Path, frames: int, meta: dict, state: dict, replay_buffer=None, keep: int = 2) -> Path:
    root = Path(run_dir) / "checkpoints"
    root.mkdir(parents=True, exist_ok=True)
    name = f"ckpt_{frames:012d}"
    final = root / name
    tmp = root / f".{name}.tmp{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    (tmp / "meta.json").write_text(json.dumps({**meta, "frames": frames}, indent=2))
    torch.save(state, tmp / "state.pt")
    if replay_buffer is not None and len(replay_buffer) > 0:
        replay_buffer.dumps(tmp / "buffer")
    fsync_path(tmp)
    if final.exists():  # same frame count saved twice (e.g. end of a resumed run): replace it
        shutil.rmtree(final)
    os.replace(tmp, final)
    latest_tmp = root / f".{LATEST}.tmp{os.getpid()}"
    latest_tmp.write_text(name)
    os.replace(latest_tmp, root / LATEST)
    fsync_path(root)
    _prune(root, keep, newest=name)
    return final


def fsync_path(path: Path) -> None:
    """Flushes a file's or a folder's entries to disk (atomic writes: before and after the rename)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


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
        ckpt = p / "checkpoints" / latest.read_text().strip()
        if (ckpt / "meta.json").is_file():
            return ckpt
    if not p.exists():
        raise UserError(f"checkpoint.load={path}: no such file or folder; pass a run folder or one of its checkpoints/ckpt_* folders")
    raise UserError(f"checkpoint.load={path}: no checkpoint there; pass a run folder that holds checkpoints/, or a checkpoints/ckpt_* folder")


def read_checkpoint(ckpt: Path) -> tuple[dict, dict]:
    """(meta, state) of a checkpoint folder; a damaged one is a user mistake, not a traceback."""
    try:
        meta = json.loads((ckpt / "meta.json").read_text())
    except (OSError, ValueError) as err:
        raise UserError(f"checkpoint {ckpt}: meta.json is unreadable ({err}); pass an intact checkpoint") from None
    try:
        # weights_only: only tensors and plain containers are unpickled; no code from the file runs
        state = torch.load(ckpt / "state.pt", map_location="cpu", weights_only=True)
    except Exception as err:  # torch raises many types for a corrupt or hostile file
        raise UserError(f"checkpoint {ckpt}: state.pt is corrupt or not a unified checkpoint ({type(err).__name__}); pass an intact checkpoint") from None
    return meta, state


def check_compatible(meta: dict, expected: dict, source: Any) -> None:
    """Refuses a checkpoint made for another env, algorithm, network or shape."""
    for key, want in expected.items():
        have = meta.get(key)
        if have != want:
            hint = " ".join(f"{k}={meta.get(k)}" for k in ("env", "algo", "network") if meta.get(k) is not None)
            raise UserError(f"checkpoint {source} was made with {key}={have}, this run has {key}={want}; run with {hint} or load another checkpoint")


def load_replay_buffer(ckpt: Path, replay_buffer) -> Optional[int]:
    if replay_buffer is None or not (ckpt / "buffer").is_dir():
        return None
    replay_buffer.loads(ckpt / "buffer")
    return len(replay_buffer)
