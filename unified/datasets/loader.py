"""Reading a dataset: `load_dataset` checks every file against dataset.json before it maps the
raw arrays (no pickle) and returns `Demonstrations`; damage is one line for the user."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Optional

import numpy as np
import torch
from tensordict import TensorDict

from unified.common.errors import UserError
from unified.datasets.format import (
    DATA,
    DATASET_DIR,
    EPISODE_KEY,
    FORMAT,
    INFO,
    STATS_JSON,
    VERSION,
    describe_action_spec,
    describe_observation,
)

IN_MEMORY_BYTES = (
    1 << 30
)  # datasets up to this size are copied to the device to train on; larger ones stay memory-mapped


class Demonstrations:
    """A loaded dataset: `data` is the flat memory-mapped TensorDict [frames] (read-only)."""

    def __init__(self, path: Path, info: dict, data: TensorDict, stats: Optional[dict]):
        self.path, self.info, self.data, self.stats = path, info, data, stats

    def __len__(self) -> int:
        return int(self.info["frames"])

    @property
    def average_episode_reward(self) -> Optional[float]:
        return None if not self.stats else self.stats["episodes"]["average_reward"]

    def check(self, observation_shape, action_spec, observation_dtype=None) -> None:
        """Refuses a dataset recorded on an env with other observations or actions."""
        obs, act = self.info["observation"], self.info["action"]
        want_obs = describe_observation(observation_shape, observation_dtype or obs["dtype"])
        if obs != want_obs:
            raise UserError(
                f"algo.dataset={self.path}: its observations are {obs['dtype']}{obs['shape']}, this env's are "
                f"{want_obs['dtype']}{want_obs['shape']}; "
                "record a dataset on this env (same env options, frame_stack) or pick its env"
            )
        want = describe_action_spec(action_spec)
        keys = ("kind", "shape", "dtype", "n") if want["kind"] == "discrete" else ("kind", "shape", "dtype")
        differs = [k for k in keys if act.get(k) != want.get(k)]
        if want["kind"] == "continuous" and not differs:
            try:
                same = np.allclose(act["low"], want["low"]) and np.allclose(act["high"], want["high"])
            except (KeyError, TypeError, ValueError):  # bounds missing or garbled in dataset.json
                same = False
            differs = [] if same else ["bounds"]
        if differs:
            raise UserError(
                f"algo.dataset={self.path}: its actions are {_action_text(act)}, this env's are {_action_text(want)}; "
                f"record a dataset on this env or pick its env"
            )

    def pairs(self, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """(observations, actions) to train on: on `device` when small, memory-mapped otherwise."""
        obs, act = self.data["observation"], self.data["action"]
        if obs.numel() * obs.element_size() + act.numel() * act.element_size() <= IN_MEMORY_BYTES:
            return torch.as_tensor(obs).to(device, copy=True), torch.as_tensor(act).to(device, copy=True)
        return obs, act


def _action_text(a: dict) -> str:
    if a.get("kind") == "discrete":
        return f"discrete with {a.get('n')} choices ({a.get('spec')}{a.get('shape')})"
    return f"continuous {a.get('dtype')}{a.get('shape')}"


def find_dataset(path: str | Path, option: str = "algo.dataset") -> Path:
    """A dataset folder, or the dataset of a run folder that recorded one."""
    p = Path(path).expanduser()
    if (p / INFO).is_file():
        return p
    if (p / DATASET_DIR / INFO).is_file():
        return p / DATASET_DIR
    if not p.exists():
        raise UserError(
            f"{option}={path}: no such file or folder; "
            f"pass the dataset folder a mode=record run wrote (RUN_DIR/{DATASET_DIR}) or that run folder"
        )
    raise UserError(
        f"{option}={path}: no dataset there (no {INFO}); "
        f"pass the dataset folder a mode=record run wrote (RUN_DIR/{DATASET_DIR}) or that run folder"
    )


def load_dataset(path: str | Path, option: str = "algo.dataset") -> Demonstrations:
    """Opens a dataset, checking it is whole first; any damage is a user mistake (one line)."""
    root = find_dataset(path, option)
    bad = f"{option}={path}"
    try:
        info = json.loads((root / INFO).read_text())
    except (OSError, ValueError, RecursionError) as err:
        raise UserError(f"{bad}: {INFO} is unreadable ({type(err).__name__}); record the dataset again") from None
    if not isinstance(info, dict) or info.get("format") != FORMAT:
        raise UserError(f"{bad}: {INFO} is not a unified dataset description; pass a folder written by mode=record")
    if info.get("version") != VERSION:
        raise UserError(
            f"{bad}: dataset format version {info.get('version')}, this unified reads version {VERSION}; "
            "record it again"
        )
    try:
        frames, fields = int(info["frames"]), dict(info["fields"])
        for key in ("observation", "action"):
            info[key]["shape"], info[key]["dtype"]  # noqa: B018  (present and well-formed)
        for name in ("observation", "action", "next/reward", "next/done", EPISODE_KEY):
            fields[name]  # noqa: B018
        expected = {name: math.prod(f["shape"]) * _itemsize(f["dtype"]) for name, f in fields.items()}
        if any(f["shape"][0] != frames for f in fields.values()):
            raise ValueError("row counts differ")
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as err:
        raise UserError(f"{bad}: {INFO} is damaged ({type(err).__name__}: {err}); record the dataset again") from None
    for name, size in expected.items():
        file = root / DATA / f"{name}.memmap"
        if not file.is_file():
            raise UserError(f"{bad}: {DATA}/{name}.memmap is missing; the dataset is incomplete, record it again")
        if file.stat().st_size != size:
            raise UserError(
                f"{bad}: {DATA}/{name}.memmap has {file.stat().st_size} bytes, {size} expected: "
                "the dataset is truncated or damaged; record it again"
            )
    try:
        data = TensorDict.load_memmap(root / DATA, allow_pickle=False)  # raw arrays only: no code from the folder runs
    except Exception as err:  # tensordict raises many types for a damaged folder
        raise UserError(f"{bad}: {DATA}/ is damaged ({type(err).__name__}); record the dataset again") from None
    for name, f in fields.items():
        key = tuple(name.split("/")) if "/" in name else name
        value = data.get(key, None)
        if value is None or list(value.shape) != f["shape"] or str(value.dtype).replace("torch.", "") != f["dtype"]:
            raise UserError(f"{bad}: {DATA}/ does not match {INFO} at {name}; record the dataset again")
    stats = None
    if (root / STATS_JSON).exists():  # optional; damaged, it is refused like the rest (it feeds the run's summary)
        try:
            stats = json.loads((root / STATS_JSON).read_text())
            for per in ("episodes", "windows"):
                value = stats[per]["average_reward"]
                if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
                    raise TypeError(f"{per}.average_reward is not a number")
        except (OSError, ValueError, RecursionError, KeyError, TypeError) as err:
            raise UserError(
                f"{bad}: {STATS_JSON} is damaged ({type(err).__name__}); delete it (the dataset is then used without "
                "its statistics) or record the dataset again"
            ) from None
    return Demonstrations(root, info, data, stats)


def _itemsize(dtype: str) -> int:
    t = getattr(torch, dtype, None)
    if not isinstance(t, torch.dtype):
        raise ValueError(f"unknown dtype {dtype!r}")
    return torch.empty((), dtype=t).element_size()
