"""The dataset format's names (format id, version, file names, the transition fields) and what
describes a dataset: its specs as JSON and the thesis's statistics (Tables 4, 7, 9)."""

from __future__ import annotations

import numpy as np
import torch
from torchrl.data import Categorical, OneHot

from unified.metrics.episodes import episode_returns
from unified.metrics.thesis import thesis_datasets

FORMAT = "unified-demonstrations"
VERSION = 1
DATASET_DIR = "dataset"  # the folder mode=record writes in its run folder
INFO, STATS_JSON, STATS_MD, DATA = "dataset.json", "stats.json", "stats.md", "data"

# (key in the collector's batch, key in the dataset). Everything a TorchRL collector yields for a
# transition, so TorchRL losses (including offline-RL ones) can read a dataset as it is.
TRANSITION_KEYS = [
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "truncated"),
]
EPISODE_KEY = "episode"  # int64 episode id per row, increasing along the rows


# ---------------------------------------------------------------------------- specs
def describe_action_spec(spec) -> dict:
    """The action spec as plain JSON (what a dataset must match to be used on an env)."""
    out = {"spec": type(spec).__name__, "shape": list(spec.shape), "dtype": str(spec.dtype).replace("torch.", "")}
    if isinstance(spec, (Categorical, OneHot)):
        out.update(kind="discrete", n=int(spec.space.n))
    else:
        out.update(kind="continuous", low=spec.space.low.flatten().tolist(), high=spec.space.high.flatten().tolist())
    return out


def describe_observation(shape, dtype) -> dict:
    return {"shape": list(shape), "dtype": str(dtype).replace("torch.", "")}


# ---------------------------------------------------------------------------- statistics
def statistics(rewards: np.ndarray, dones: np.ndarray, window: int = 1000) -> dict:
    """The thesis's dataset statistics (Tables 4, 7, 9) of N streams of T steps.

    rewards, dones: [N, T] (one row per env copy, in time order). `episodes` are the complete
    episodes (ended by a done flag inside the recording; each stream's last, unfinished one is
    left out); `windows` are the thesis's own "episodes" (section 4.1: sums over fixed blocks of
    `window` interactions of one stream; a stream's last, partial block is left out).
    Standard deviations are population ones (ddof=0).
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    dones = np.asarray(dones, dtype=bool)
    if rewards.ndim != 2 or rewards.shape != dones.shape:
        raise ValueError(f"rewards and dones must both be [N, T], got {rewards.shape} and {dones.shape}")
    n, t = rewards.shape
    returns = np.zeros(0)
    if n and t:
        by_time = episode_returns(torch.tensor(rewards), torch.tensor(dones))  # ordered by step, then stream
        streams, steps = np.nonzero(dones)  # stream after stream: the order the returns are summarised in
        returns = np.empty(len(by_time))
        returns[np.lexsort((streams, steps))] = by_time
    incomplete = int((~dones[:, -1]).sum()) if t else 0  # each stream's last episode, when it is still open
    full = t // window
    sums = rewards[:, : full * window].reshape(n, full, window).sum(-1).ravel() if full else np.zeros(0)
    return {
        "interactions": int(n * t),
        "streams": int(n),
        "incomplete_episodes": incomplete,
        "episodes": _summary(returns.tolist()),
        "windows": {"window": int(window), **_summary(sums.tolist())},
    }


def _summary(values: list[float]) -> dict:
    if not values:
        return {"count": 0, "average_reward": None, "std_dev": None, "max_reward": None, "min_reward": None}
    a = np.asarray(values, dtype=np.float64)
    return {
        "count": int(a.size),
        "average_reward": float(a.mean()),
        "std_dev": float(a.std()),
        "max_reward": float(a.max()),
        "min_reward": float(a.min()),
    }


def statistics_table(stats: dict, demonstrator: str, env: str) -> str:
    """The thesis's dataset table (Tables 4, 7, 9) as Markdown; its own row below ours when it has one."""

    def fmt(v):
        return "-" if v is None else f"{v:.1f}" if abs(v) >= 100 else f"{v:.3g}"

    lines = [
        "| demonstrator | env | per | environment interactions | count | average reward | std. dev. "
        "| maximal reward | minimal reward |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for per, s in (("episode", stats["episodes"]), (f"{stats['windows']['window']} steps", stats["windows"])):
        lines.append(
            f"| {demonstrator} | {env} | {per} | {stats['interactions']} | {s['count']} | {fmt(s['average_reward'])} "
            f"| {fmt(s['std_dev'])} | {fmt(s['max_reward'])} | {fmt(s['min_reward'])} |"
        )
    row = thesis_datasets().get(env)
    if row:
        lines.append(
            f"| {row['demonstrator']} (thesis, Table {row['table']}) | {env} | 1000 steps | {row['interactions']} | - "
            f"| {row['average_reward']} | {row['std_dev']} | {row['max_reward']} | {row['min_reward']} |"
        )
    return "\n".join(lines)
