"""Checkpoints: written atomically, loaded without executing code from the file.

Layout in a run folder:
    checkpoints/ckpt_<frames>/meta.json   what it is (env, algorithm, network, shapes, frames) and its format
                                          ("format": "unified-checkpoint", "format_version": 2; none: format 1)
    checkpoints/ckpt_<frames>/state.pt    tensors and plain values only (torch.load weights_only)
    checkpoints/ckpt_<frames>/buffers/<name>/   a replay buffer (unified/loop/buffer_store.py): buffer.json says
                                          its capacity, length, write cursor, write count and arrays; the arrays'
                                          FILLED rows are raw-byte chunk files (pixels stay uint8, each frame of a
                                          frame-stack buffer once), those unchanged since the run's previous
                                          checkpoint hard-linked from it; sampler.pt only for a stateful sampler
    checkpoints/latest                    the name of the newest complete checkpoint
A checkpoint is built in a temporary folder and renamed into place, then `latest` is replaced
with os.replace: a kill at any moment leaves the previous checkpoint whole.

Nothing in a checkpoint is unpickled: state.pt and sampler.pt go through torch.load(weights_only=True),
buffer chunks are raw arrays whose sizes are checked against buffer.json before they are read
(TorchRL's own `ReplayBuffer.loads` unpickles a prefetch file and would dump the whole
preallocated storage). Restoring a buffer is exact: the same rows, length, cursor and write count,
so later `extend` and `sample` calls (under the same RNG state) give what the saved buffer would.
Checkpoints of format 1 (buffers as buffer.json + <i>.bin) are read and resumed as they are."""

from __future__ import annotations

import json
import os
import re
import shutil
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Optional

import torch

from unified.common.durable_io import fsync_path, torch_save, write_synced
from unified.common.errors import UserError
from unified.common.safe_io import read_json
from unified.envs.base import env_state, env_state_exact, load_env_state
from unified.loop import buffer_store
from unified.loop.state import tensordict_from_items, tensordict_items

LATEST = "latest"
BUFFERS = "buffers"  # a checkpoint's replay buffers, one folder per name
OLD_BUFFER = "buffer"  # TorchRL's dump, written before buffers/: no longer read (it unpickles)
BUFFER_INFO = buffer_store.BUFFER_INFO
SAMPLER_STATE = buffer_store.SAMPLER_STATE
BUFFER_FORMAT, BUFFER_VERSION = buffer_store.BUFFER_FORMAT, buffer_store.BUFFER_VERSION
# meta.json names its format: 1 (no such keys) is read and resumed as well; a newer one is refused in one line
CHECKPOINT_FORMAT = {"format": "unified-checkpoint", "format_version": 2}
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")  # a buffer's name is a folder name
_CKPT_NAME = re.compile(r"ckpt_[0-9]{1,20}")


def save_checkpoint(run_dir: Path, frames: int, meta: dict, state: dict, replay_buffers=None, keep: int = 2) -> Path:
    """Writes checkpoints/ckpt_<frames>; `replay_buffers`: {name: ReplayBuffer} (or one buffer, saved as "replay")."""
    buffers = named_buffers(replay_buffers)
    root = Path(run_dir) / "checkpoints"
    name = f"ckpt_{frames:012d}"
    final = root / name
    tmp = root / f".{name}.tmp{os.getpid()}"
    latest_tmp = root / f".{LATEST}.tmp{os.getpid()}"
    _refuse_links(root, final, tmp, latest_tmp, root / LATEST)  # never written (or removed) through a link
    root.mkdir(parents=True, exist_ok=True)
    if tmp.is_dir():  # this pid's own leftover (a pid reused after a kill)
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        write_synced(tmp / "meta.json", json.dumps({**meta, "frames": frames, **CHECKPOINT_FORMAT}, indent=2))
        torch_save(state, tmp / "state.pt")
        fsync_path(tmp / "state.pt")
        saved = {name: save_replay_buffer(buffer, tmp / BUFFERS / name) for name, buffer in buffers.items()}
        fsync_path(tmp)
        if final.exists():  # same frame count saved twice (e.g. end of a resumed run): replace it
            shutil.rmtree(final)
        os.replace(tmp, final)
        for buffer_name, buffer in buffers.items():  # the next checkpoint links the chunks unchanged since
            buffer_store.remember(buffer, final / BUFFERS / buffer_name, saved[buffer_name])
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


LINK_FIX = "remove the link (unified writes a run's checkpoints only into real folders), then resume=true"
_OWN_CKPT = re.compile(r"ckpt_([0-9]{12,20})")  # the names save_checkpoint writes
_OWN_TMP = re.compile(r"\.(ckpt_[0-9]{12,20}|" + LATEST + r")\.tmp[0-9]+")  # its temporary folder and file


def _refuse_links(*paths: Path) -> None:
    for path in paths:
        if path.is_symlink():
            raise UserError(f"{path} is a symbolic link where a checkpoint is written; {LINK_FIX}")


def _own_checkpoint_frames(folder: Path) -> Optional[int]:
    """The frame count of a checkpoint folder save_checkpoint wrote (its exact name, a real folder, a meta.json
    of those frames); None for anything else, which pruning leaves alone."""
    match = _OWN_CKPT.fullmatch(folder.name)
    meta = folder / "meta.json"
    if match is None or folder.is_symlink() or not folder.is_dir() or meta.is_symlink() or not meta.is_file():
        return None
    frames = int(match.group(1))
    if folder.name != f"ckpt_{frames:012d}":
        return None
    try:
        info = json.loads(meta.read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    return frames if isinstance(info, dict) and type(info.get("frames")) is int and info["frames"] == frames else None


def _prune(root: Path, keep: int, newest: str) -> None:
    """Removes all but the `keep` newest of this run's own checkpoints; nothing else in checkpoints/."""
    ours = sorted((frames, p) for p in root.iterdir() if (frames := _own_checkpoint_frames(p)) is not None)
    for _, old in ours[: max(0, len(ours) - max(keep, 1))]:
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
    check_format(meta, ckpt)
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


def check_format(meta: dict, ckpt: Path) -> int:
    """The checkpoint format meta.json names (1: none named, as before formats were named); a format this code
    does not know, or a newer version of it, is one line."""
    if "format" not in meta and "format_version" not in meta:
        return 1
    version, known = meta.get("format_version"), CHECKPOINT_FORMAT["format_version"]
    if meta.get("format") != CHECKPOINT_FORMAT["format"] or type(version) is not int or version < 1:
        raise UserError(
            f"checkpoint {ckpt}: meta.json names format {str(meta.get('format'))[:60]!r} version "
            f"{str(version)[:20]}, not a unified checkpoint; pass an intact checkpoint"
        )
    if version > known:
        raise UserError(
            f"checkpoint {ckpt} has checkpoint format version {version}, newer than this unified reads ({known}); "
            "upgrade unified (pip install -U unified) to load it"
        )
    return version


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


def save_replay_buffer(buffer, folder: Path) -> buffer_store.Saved:
    """Writes `buffer` into `folder` in format 2 (unified/loop/buffer_store.py): its rows in chunks, those unchanged
    since its last checkpoint of this run linked from there; its length, write cursor and write count
    (buffer.json); its sampler's / generator's state when it has one (sampler.pt)."""
    sampler_state = buffer.sampler.state_dict()
    rng = getattr(buffer, "_rng", None)
    extra = None
    if sampler_state or rng is not None:
        extra = {"sampler": sampler_state, "rng": None if rng is None else (rng.get_state(), str(rng.device))}
    saved = buffer_store.save_buffer(buffer, folder, extra)
    fsync_path(folder.parent)
    return saved


def load_replay_buffer(ckpt: Path, replay_buffers, expect: Optional[Mapping[str, tuple]] = None) -> dict[str, int]:
    """Restores each named buffer (a fresh, empty one of the saved capacity) from checkpoint `ckpt` (buffer
    format 1 or 2); returns {name: length}. `expect`: {"observation": (row shape, dtype), "next/observation": ...}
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
    read = buffer_store.read_buffer
    loaded = {name: read(root / name, ckpt, name, buffer, expect or {}) for name, buffer in buffers.items()}
    for name, buffer in buffers.items():
        buffer_store.fill(buffer, *loaded[name])
    return {name: len(buffer) for name, buffer in buffers.items()}


def remove_leftovers(run_dir: Path) -> None:
    """Removes the temporary folders and files of checkpoint writes that a kill interrupted."""
    root = Path(run_dir) / "checkpoints"
    _refuse_links(root)
    if not root.is_dir():
        return
    for tmp in root.iterdir():
        if not _OWN_TMP.fullmatch(tmp.name) or tmp.is_symlink():  # only ours, and never through a link
            continue
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
        elif tmp.is_file():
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
