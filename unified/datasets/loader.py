"""Reading a dataset: `load_dataset` checks every file against dataset.json before it maps the
raw arrays (no pickle) and returns `Demonstrations`; damage is one line for the user."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Optional

import numpy as np
import torch
from tensordict import TensorDict

from unified.common.errors import UserError, one_line
from unified.common.specs import check_transitions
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
from unified.networks.base import is_dict_shape

IN_MEMORY_BYTES = (
    1 << 30
)  # datasets up to this size are copied to the device to train on; larger ones stay memory-mapped


class Demonstrations:
    """A loaded dataset: `data` is the flat TensorDict [frames] of copy-on-write memory maps: the files were
    opened read-only, so nothing written into these tensors ever reaches the dataset."""

    def __init__(self, path: Path, info: dict, data: TensorDict, stats: Optional[dict]):
        self.path, self.info, self.data, self.stats = path, info, data, stats
        self._checked_actions: Optional[dict] = None  # the action spec (described) the rows were checked against

    def __len__(self) -> int:
        return int(self.info["frames"])

    @property
    def average_episode_reward(self) -> Optional[float]:
        return None if not self.stats else self.stats["episodes"]["average_reward"]

    def observation_keys(self) -> tuple[str, ...]:
        """The observation keys the dataset holds (now and next): "observation", and a dict env's others."""
        return tuple(self.info.get("observations") or ("observation",))

    def check(self, observation_shape, action_spec, observation_dtype=None) -> None:
        """Refuses a dataset recorded on an env with other observations or actions. Dict observations
        (`observation_shape` {key: shape}, `observation_dtype` None or {key: dtype}): every key the policy reads."""
        act = self.info["action"]
        if is_dict_shape(observation_shape):
            described = self.info.get("observations") or {"observation": self.info["observation"]}
            for key, shape in observation_shape.items():
                if key not in described:
                    raise UserError(
                        f"algo.dataset={self.path}: it holds no observation key {key!r} (it has "
                        f"{', '.join(described)}); record a dataset on this env (same env options) or pick its env"
                    )
                dtype = (observation_dtype or {}).get(key) or described[key]["dtype"]
                self._check_observation(described[key], describe_observation(shape, dtype), key)
        else:
            obs = self.info["observation"]
            self._check_observation(obs, describe_observation(observation_shape, observation_dtype or obs["dtype"]))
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
        if want != self._checked_actions:  # the values, once per spec: a dataset's actions are read through here
            check_transitions(
                self.data,
                action_spec,
                f"algo.dataset={self.path}",
                "record the dataset again",
                observation_keys=self.observation_keys(),
            )
            self._checked_actions = want

    def _check_observation(self, have: dict, want: dict, key: str = "observation") -> None:
        if have != want:
            what = "observations" if key == "observation" else f"{key} observations"
            raise UserError(
                f"algo.dataset={self.path}: its {what} are {have['dtype']}{have['shape']}, this env's are "
                f"{want['dtype']}{want['shape']}; "
                "record a dataset on this env (same env options, frame_stack) or pick its env"
            )

    def pairs(self, device: torch.device, keys=("observation",)) -> tuple:
        """(observations, actions) to train on: on `device` when small, memory-mapped otherwise. The observations
        are the tensor of "observation", or with several `keys` (dict observations) a TensorDict of them."""
        act = self.data["action"]
        obs = self.data["observation"] if tuple(keys) == ("observation",) else self.data.select(*keys)
        size = obs.bytes() if isinstance(obs, TensorDict) else obs.numel() * obs.element_size()
        if size + act.numel() * act.element_size() <= IN_MEMORY_BYTES:
            obs = obs.to(device).clone() if isinstance(obs, TensorDict) else torch.as_tensor(obs).to(device, copy=True)
            return obs, torch.as_tensor(act).to(device, copy=True)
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


# a field names a file under data/: letters, digits and "_", nested by "/" (no "..", no absolute path)
FIELD_NAME = re.compile(r"[A-Za-z0-9_]{1,64}(/[A-Za-z0-9_]{1,64}){0,3}")


def load_dataset(path: str | Path, option: str = "algo.dataset") -> Demonstrations:
    """Opens a dataset, checking it is whole first; any damage is a user mistake (one line). Every file is
    opened read-only and its size checked against dataset.json before it is mapped: nothing in the folder is
    ever created, extended or written (tensordict's `load_memmap` would grow a file that its meta.json says is
    larger, so the arrays are mapped here, copy-on-write, and its meta.json is only checked)."""
    root = find_dataset(path, option)
    bad = f"{option}={path}"
    again = "record the dataset again"
    info = _read_json(root / INFO, bad, again)
    if not isinstance(info, dict) or info.get("format") != FORMAT:
        raise UserError(f"{bad}: {INFO} is not a unified dataset description; pass a folder written by mode=record")
    if info.get("version") != VERSION:
        raise UserError(
            f"{bad}: dataset format version {info.get('version')}, this unified reads version {VERSION}; "
            "record it again"
        )
    try:
        frames, fields = info["frames"], dict(info["fields"])
        if type(frames) is not int or frames < 0:
            raise ValueError(f"frames is {frames!r}")
        for key in ("observation", "action"):
            info[key]["shape"], info[key]["dtype"]  # noqa: B018  (present and well-formed)
        described = {"observation": info["observation"]}  # dict observations: each key's description besides
        if info.get("observations") is not None:
            described = dict(info["observations"])
            if described.get("observation", info["observation"]) != info["observation"]:
                raise ValueError("observations/observation differs from observation")
            described.setdefault("observation", info["observation"])
            for key, d in described.items():
                if not (isinstance(key, str) and FIELD_NAME.fullmatch(key)) or key in ("action", "next", EPISODE_KEY):
                    raise ValueError(f"observation key {str(key)[:40]!r}")
                d["shape"], d["dtype"]  # noqa: B018
                fields[key], fields[f"next/{key}"]  # noqa: B018  (each key recorded now and next)
        for name in ("observation", "action", "next/reward", "next/done", EPISODE_KEY):
            fields[name]  # noqa: B018
        expected = {}
        for name, f in fields.items():
            shape = f["shape"]
            if not (isinstance(name, str) and FIELD_NAME.fullmatch(name)):
                raise ValueError(f"field name {name!r}")
            if not isinstance(shape, list) or not shape or any(type(d) is not int or d < 0 for d in shape):
                raise ValueError(f"{name}: shape {shape!r}")
            if shape[0] != frames:
                raise ValueError("row counts differ")
            expected[name] = (shape, _dtype(f["dtype"]))
        for name, description in (
            *((n, (key, d)) for key, d in described.items() for n in (key, f"next/{key}")),
            ("action", ("action", info["action"])),
        ):
            what, d = description
            if name in expected and (expected[name][0][1:] != d["shape"] or fields[name]["dtype"] != d["dtype"]):
                raise ValueError(f"{name} is not the {what} it describes")
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as err:
        raise UserError(f"{bad}: {INFO} is damaged ({type(err).__name__}: {one_line(err, 120)}); {again}") from None
    sizes = {}
    for name, (shape, dtype) in expected.items():
        file = root / DATA / f"{name}.memmap"
        size = math.prod(shape) * dtype.itemsize
        if not file.is_file():
            raise UserError(f"{bad}: {DATA}/{name}.memmap is missing; the dataset is incomplete, {again}")
        if file.stat().st_size != size:
            raise UserError(
                f"{bad}: {DATA}/{name}.memmap has {file.stat().st_size} bytes, {size} expected: "
                f"the dataset is truncated or damaged; {again}"
            )
        sizes[name] = size
    _check_tensordict_meta(root / DATA, expected, frames, bad, again)
    data = TensorDict({}, batch_size=[frames])
    for name, (shape, dtype) in expected.items():
        try:  # copy-on-write: the file is opened read-only, and a write into the tensor never reaches it
            raw = (
                np.memmap(root / DATA / f"{name}.memmap", dtype=np.uint8, mode="c", shape=(sizes[name],))
                if sizes[name]
                else np.zeros(0, dtype=np.uint8)
            )
        except (OSError, ValueError) as err:  # e.g. shorter than it was a moment ago
            raise UserError(f"{bad}: {DATA}/{name}.memmap is unreadable ({type(err).__name__}); {again}") from None
        try:
            data.set(tuple(name.split("/")), torch.from_numpy(raw).view(dtype).reshape(shape))
        except (RuntimeError, KeyError, ValueError, TypeError) as err:  # e.g. "next" both a field and a folder
            raise UserError(
                f"{bad}: {INFO} lists field {name}, which clashes with another ({type(err).__name__}); {again}"
            ) from None
    _check_rows(data, info, bad, again)
    stats = None
    if (root / STATS_JSON).exists():  # optional; damaged, it is refused like the rest (it feeds the run's summary)
        fix = "delete it (the dataset is then used without its statistics) or record the dataset again"
        stats = _read_json(root / STATS_JSON, bad, fix)
        try:
            for per in ("episodes", "windows"):
                value = stats[per]["average_reward"]
                if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
                    raise TypeError(f"{per}.average_reward is not a number")
        except (KeyError, TypeError, IndexError) as err:
            raise UserError(f"{bad}: {STATS_JSON} is damaged ({type(err).__name__}); {fix}") from None
    return Demonstrations(root, info, data, stats)


def _read_json(path: Path, bad: str, fix: str):
    try:
        return json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError, RecursionError) as err:  # ValueError: not UTF-8 or not JSON
        raise UserError(f"{bad}: {path.name} is unreadable ({type(err).__name__}); {fix}") from None


def _check_tensordict_meta(data_dir: Path, expected: dict, frames: int, bad: str, again: str) -> None:
    """tensordict's own meta.json files (what `TensorDict.load_memmap` would read) must say what dataset.json
    says: a dataset whose descriptions disagree is damaged, even though only dataset.json is used here."""
    folders: dict[tuple, dict] = {}
    for name, (shape, dtype) in expected.items():
        *parents, leaf = name.split("/")
        folders.setdefault(tuple(parents), {})[leaf] = (shape, dtype)
    for parents, leaves in folders.items():
        relative = "/".join((DATA, *parents, "meta.json"))
        meta = _read_json(data_dir.joinpath(*parents, "meta.json"), bad, again)
        try:
            agrees = meta["shape"] == [frames] and all(
                meta[leaf]["shape"] == shape and meta[leaf]["dtype"] == str(dtype)
                for leaf, (shape, dtype) in leaves.items()
            )
        except (KeyError, TypeError, IndexError):
            agrees = False
        if not agrees:
            raise UserError(
                f"{bad}: {relative} does not match {INFO} (shapes or dtypes differ): it is damaged; {again}"
            )


def _check_rows(data: TensorDict, info: dict, bad: str, again: str) -> None:
    """The values no env spec is needed for: episode ids from 0 up, never decreasing, fewer than `episodes`;
    done flags true/false (the env's action spec is checked at `Demonstrations.check`)."""
    episode = data.get(EPISODE_KEY)
    if episode.is_floating_point() or episode.dtype == torch.bool or episode.dim() != 1:
        raise UserError(f"{bad}: {DATA}/{EPISODE_KEY} is not one whole number per row; {again}")
    if episode.numel():
        episodes = info.get("episodes")
        limit = episodes if type(episodes) is int else None
        if (
            int(episode[0]) != 0
            or bool((episode[1:] < episode[:-1]).any())
            or (limit is not None and int(episode[-1]) >= limit)
        ):
            raise UserError(
                f"{bad}: {DATA}/{EPISODE_KEY}.memmap holds episode ids that do not count up from 0"
                f"{'' if limit is None else f' to fewer than the {limit} episodes of {INFO}'}: it is damaged; {again}"
            )
    check_transitions(data, None, bad, again)  # flags and rewards; the actions need the env's spec


DTYPES = {
    name: getattr(torch, name)
    for name in ("bool", "uint8", "int8", "int16", "int32", "int64", "float16", "bfloat16", "float32", "float64")
}


def _dtype(name) -> torch.dtype:
    if not isinstance(name, str) or name not in DTYPES:
        raise ValueError(f"unknown dtype {str(name)[:40]!r}")
    return DTYPES[name]
