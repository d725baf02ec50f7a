"""Demonstration datasets: written by `mode=record`, read by the imitation-learning algorithms.

A dataset is one folder (docs/datasets.md has the layout and why it was chosen):

    dataset/
      dataset.json   what it is: format version, env, demonstrator, specs, sizes, field list
      stats.json     the thesis's dataset statistics (Tables 4, 7, 9), per episode and per window
      stats.md       the same as a Markdown table, with the thesis's row where it has one
      data/          a TensorDict memory-mapped folder (`TensorDict.memmap`): one raw file per
                     field (`observation.memmap`, `next/reward.memmap`, ...), no pickle

Rows are transitions, flat `[frames]`, stream-major: env copy k of the N recorded in parallel
holds rows k*T .. (k+1)*T-1, in time order, so every episode is a contiguous run of rows.
Writes go to a hidden temporary folder that is renamed into place when complete; an existing
dataset is never replaced. Loading reads raw arrays only (`allow_pickle=False`) and checks every
file's size against dataset.json first, so a truncated or hand-edited dataset is refused with one
line instead of being read as garbage.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import warnings
from pathlib import Path
from typing import Optional

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Categorical, OneHot

from unified.checkpoint import fsync_path
from unified.errors import UserError
from unified.metrics.thesis import thesis_datasets

FORMAT = "unified-demonstrations"
VERSION = 1
DATASET_DIR = "dataset"  # the folder mode=record writes in its run folder
INFO, STATS_JSON, STATS_MD, DATA = "dataset.json", "stats.json", "stats.md", "data"
IN_MEMORY_BYTES = 1 << 30  # datasets up to this size are copied to the device to train on; larger ones stay memory-mapped

# (key in the collector's batch, key in the dataset). Everything a TorchRL collector yields for a
# transition, so TorchRL losses (including offline-RL ones) can read a dataset as it is.
TRANSITION_KEYS = ["observation", "action", ("next", "observation"), ("next", "reward"),
                   ("next", "done"), ("next", "terminated"), ("next", "truncated")]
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
    returns, incomplete = [], 0
    for r, d in zip(rewards, dones):
        total = 0.0
        for value, done in zip(r, d):
            total += value
            if done:
                returns.append(total)
                total = 0.0
        incomplete += int(len(d) > 0 and not d[-1])
    n, t = rewards.shape
    full = t // window
    sums = rewards[:, : full * window].reshape(n, full, window).sum(-1).ravel() if full else np.zeros(0)
    return {"interactions": int(n * t), "streams": int(n), "incomplete_episodes": incomplete,
            "episodes": _summary(returns), "windows": {"window": int(window), **_summary(sums.tolist())}}


def _summary(values: list[float]) -> dict:
    if not values:
        return {"count": 0, "average_reward": None, "std_dev": None, "max_reward": None, "min_reward": None}
    a = np.asarray(values, dtype=np.float64)
    return {"count": int(a.size), "average_reward": float(a.mean()), "std_dev": float(a.std()),
            "max_reward": float(a.max()), "min_reward": float(a.min())}


def statistics_table(stats: dict, demonstrator: str, env: str) -> str:
    """The thesis's dataset table (Tables 4, 7, 9) as Markdown; its own row below ours when it has one."""

    def fmt(v):
        return "-" if v is None else f"{v:.1f}" if abs(v) >= 100 else f"{v:.3g}"

    lines = ["| demonstrator | env | per | environment interactions | count | average reward | std. dev. | maximal reward | minimal reward |",
             "|---|---|---|---|---|---|---|---|---|"]
    for per, s in (("episode", stats["episodes"]), (f"{stats['windows']['window']} steps", stats["windows"])):
        lines.append(f"| {demonstrator} | {env} | {per} | {stats['interactions']} | {s['count']} | {fmt(s['average_reward'])} "
                     f"| {fmt(s['std_dev'])} | {fmt(s['max_reward'])} | {fmt(s['min_reward'])} |")
    row = thesis_datasets().get(env)
    if row:
        lines.append(f"| {row['demonstrator']} (thesis, Table {row['table']}) | {env} | 1000 steps | {row['interactions']} | - "
                     f"| {row['average_reward']} | {row['std_dev']} | {row['max_reward']} | {row['min_reward']} |")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- writing
class DatasetWriter:
    """Fills a pre-allocated memory-mapped dataset of N streams x T steps, chunk by chunk, in a
    temporary folder; `finish()` adds episode ids, statistics and dataset.json, then renames the
    folder into place. Nothing is ever written over an existing dataset."""

    def __init__(self, parent: Path, num_envs: int, steps: int, first_chunk: TensorDictBase, info: dict):
        self.final = Path(parent) / DATASET_DIR
        if self.final.exists():
            raise UserError(f"{self.final} already exists; record into another run folder (datasets are never overwritten)")
        self.num_envs, self.steps, self.info = num_envs, steps, dict(info)
        self.tmp = Path(parent) / f".{DATASET_DIR}.tmp{os.getpid()}"
        shutil.rmtree(self.tmp, ignore_errors=True)
        self.tmp.mkdir(parents=True)
        row = _transitions(first_chunk)[0, 0]
        row.set(EPISODE_KEY, torch.zeros((), dtype=torch.int64))
        # contentless files of the final size, filled in place (datasets larger than RAM are fine)
        self.data = row.expand(num_envs * steps).memmap_like(self.tmp / DATA)
        self._grid = self.data.view(num_envs, steps)
        self.written = 0

    def write(self, chunk: TensorDictBase) -> None:
        """One collected batch [N, t]; the part past T steps is dropped."""
        t = min(chunk.shape[-1], self.steps - self.written)
        if t <= 0:
            return
        self._grid[:, self.written:self.written + t].update_(_transitions(chunk)[:, :t])
        self.written += t

    def finish(self, window: int) -> tuple[Path, dict]:
        if self.written != self.steps:
            raise RuntimeError(f"dataset incomplete: {self.written} of {self.steps} steps written")
        grid = self._grid
        dones = grid["next", "done"].reshape(self.num_envs, self.steps).numpy()
        rewards = grid["next", "reward"].reshape(self.num_envs, self.steps).double().numpy()
        # episode ids: stream after stream, a new id after every done and at every stream's start
        ids = np.zeros((self.num_envs, self.steps), dtype=np.int64)
        offset = 0
        for k in range(self.num_envs):
            local = np.concatenate([[0], np.cumsum(dones[k, :-1])])
            ids[k] = offset + local
            offset = int(ids[k, -1]) + 1
        grid[EPISODE_KEY].copy_(torch.from_numpy(ids))
        stats = statistics(rewards, dones, window)
        fields = {_key_name(k): {"shape": list(v.shape), "dtype": str(v.dtype).replace("torch.", "")}
                  for k, v in self.data.items(include_nested=True, leaves_only=True)}
        info = {"format": FORMAT, "version": VERSION, **self.info, "frames": self.num_envs * self.steps,
                "num_envs": self.num_envs, "steps_per_env": self.steps, "episodes": offset,
                "complete_episodes": stats["episodes"]["count"], "fields": fields, "layout": "stream-major"}
        table = statistics_table(stats, info.get("demonstrator", "?"), info.get("env", "?"))
        (self.tmp / STATS_JSON).write_text(json.dumps(stats, indent=2))
        (self.tmp / STATS_MD).write_text(f"# Demonstrations: {info.get('env')} by {info.get('demonstrator')}\n\n{table}\n")
        (self.tmp / INFO).write_text(json.dumps(info, indent=2))  # last: a folder without it is no dataset
        del self._grid, self.data  # release the memory maps before the rename
        _fsync_tree(self.tmp)
        try:
            os.rename(self.tmp, self.final)  # fails when the target appeared meanwhile: never replaces one
        except OSError:
            raise UserError(f"{self.final} appeared while recording; the new dataset stays in {self.tmp}") from None
        fsync_path(self.final.parent)
        return self.final, {**stats, "table": table}

    def abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)


def _transitions(batch: TensorDictBase) -> TensorDict:
    """The dataset's fields of a collector batch; terminated/truncated filled in when an env lacks them."""
    out = TensorDict({}, batch_size=batch.shape, device=torch.device("cpu"))
    nxt = batch.get("next")
    done = nxt.get("done")
    terminated = nxt.get("terminated", None)
    truncated = nxt.get("truncated", None)
    terminated = done.clone() if terminated is None else terminated
    truncated = (done & ~terminated) if truncated is None else truncated
    for key in TRANSITION_KEYS:
        value = {("next", "terminated"): terminated, ("next", "truncated"): truncated}.get(key)
        out.set(key, (batch.get(key) if value is None else value).cpu())
    return out


def _key_name(key) -> str:
    return "/".join(key) if isinstance(key, tuple) else key


def _fsync_tree(root: Path) -> None:
    for dirpath, _, files in os.walk(root):
        for name in files:
            fsync_path(Path(dirpath) / name)
        fsync_path(Path(dirpath))


CHUNK_BYTES = 64 << 20  # about this much of the dataset is held in memory at once while recording


def record_demonstrations(env, policy, frames: int, run_dir: Path, info: dict, window: int, device: torch.device,
                          progress=None) -> dict:
    """Rolls `policy` out greedily (as in evaluation: deterministic actions, dropout off) on
    `env` (N copies, auto-reset) for ceil(frames / N) steps per copy, into RUN_DIR/dataset."""
    from torchrl.collectors import Collector
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    n = env.batch_size.numel()
    steps = -(-frames // n)
    obs_spec = env.observation_spec["observation"]
    row_bytes = 2 * math.prod(obs_spec.shape[len(env.batch_size):]) * obs_spec.dtype.itemsize + 64
    chunk = max(1, min(steps, CHUNK_BYTES // (n * row_bytes)))
    was_training = policy.training
    policy.eval()
    collector = Collector(env, policy, frames_per_batch=n * chunk, total_frames=-1, device=device,
                          exploration_type=ExplorationType.DETERMINISTIC, auto_register_policy_transforms=False,
                          trust_policy=True, track_traj_ids=False)
    writer = None
    try:
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            for batch in collector:
                batch = batch.reshape(n, -1)
                if writer is None:
                    writer = DatasetWriter(run_dir, n, steps, batch, info)
                writer.write(batch)
                if progress is not None:
                    progress.update(writer.written * n, 0.0, None)
                if writer.written >= steps:
                    break
        path, stats = writer.finish(window)
    except BaseException:
        if writer is not None:
            writer.abort()  # a killed or failed recording leaves nothing behind, not even the temporary folder
        raise
    finally:
        collector.shutdown()
        policy.train(was_training)
    return {"mode": "record", "dataset": str(path), "frames": n * steps, "statistics": {k: v for k, v in stats.items() if k != "table"},
            "table": stats["table"]}


# ---------------------------------------------------------------------------- reading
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
            raise UserError(f"algo.dataset={self.path}: its observations are {obs['dtype']}{obs['shape']}, this env's are "
                            f"{want_obs['dtype']}{want_obs['shape']}; record a dataset on this env (same env options, frame_stack) or pick its env")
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
            raise UserError(f"algo.dataset={self.path}: its actions are {_action_text(act)}, this env's are {_action_text(want)}; "
                            f"record a dataset on this env or pick its env")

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
        raise UserError(f"{option}={path}: no such file or folder; pass the dataset folder a mode=record run wrote (RUN_DIR/{DATASET_DIR}) or that run folder")
    raise UserError(f"{option}={path}: no dataset there (no {INFO}); pass the dataset folder a mode=record run wrote (RUN_DIR/{DATASET_DIR}) or that run folder")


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
        raise UserError(f"{bad}: dataset format version {info.get('version')}, this unified reads version {VERSION}; record it again")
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
            raise UserError(f"{bad}: {DATA}/{name}.memmap has {file.stat().st_size} bytes, {size} expected: the dataset is truncated or damaged; record it again")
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
            raise UserError(f"{bad}: {STATS_JSON} is damaged ({type(err).__name__}); delete it (the dataset is then used without "
                            "its statistics) or record the dataset again") from None
    return Demonstrations(root, info, data, stats)


# ---------------------------------------------------------------------------- Minari export
def export_minari(path: str | Path, dataset_id: str, out_dir: Optional[str | Path] = None, env_id: Optional[str] = None) -> Path:
    """Writes a dataset recorded on a gymnasium env (`env=gym env.id=ID`, no pixels, no frame
    stacking) as a Minari dataset `dataset_id` (e.g. "cartpole/ppo-expert-v0") under `out_dir`
    (default: Minari's own root, MINARI_DATASETS_PATH or ~/.minari/datasets). Needs the optional
    `minari[hdf5]` package. Each episode becomes a Minari episode (T+1 observations, T actions);
    a stream's last episode, cut by the end of the recording, ends with truncation=True."""
    try:
        import gymnasium
        import minari
        from minari.data_collector import EpisodeBuffer
    except ImportError:
        raise UserError('the Minari export needs Minari: .venv/bin/pip install "minari[hdf5]"') from None
    import re

    if not re.fullmatch(r"([\w.-]+/)*[\w.]+(-[\w.]+)*-v\d+", dataset_id):
        raise UserError(f"Minari dataset id {dataset_id!r} must look like NAMESPACE/NAME-vVERSION, e.g. cartpole/ppo-expert-v0")
    demos = load_dataset(path, option="dataset")
    info, env_cfg = demos.info, demos.info.get("env_config", {})
    env_cfg = env_cfg if isinstance(env_cfg, dict) else {}
    gym_id = env_id or (env_cfg.get("id") if env_cfg.get("adapter") == "gym" else None)
    if gym_id is None:
        raise UserError(f"dataset {path} was recorded on env={info.get('env')}, not a gymnasium env (env=gym env.id=ID); "
                        "pass its gymnasium id (--env-id ID) only if its observations and actions are exactly that env's")
    if env_cfg.get("frame_stack", 1) > 1 or env_cfg.get("pixels"):
        raise UserError(f"dataset {path} holds stacked or rendered observations, not {gym_id}'s own: Minari datasets keep the env's observation space")
    env = gymnasium.make(gym_id)
    obs_space, act_space = env.observation_space, env.action_space
    if tuple(obs_space.shape or ()) != tuple(info["observation"]["shape"]) or \
            (info["action"]["kind"] == "discrete") != isinstance(act_space, gymnasium.spaces.Discrete):
        raise UserError(f"dataset {path}'s observations/actions do not have {gym_id}'s spaces ({obs_space}, {act_space})")
    data = demos.data
    episode = torch.as_tensor(data["episode"]).numpy()
    starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    ends = np.r_[starts[1:], len(episode)]
    obs, nxt = torch.as_tensor(data["observation"]).numpy(), torch.as_tensor(data["next", "observation"]).numpy()
    act = torch.as_tensor(data["action"]).numpy()
    rew = torch.as_tensor(data["next", "reward"]).numpy().reshape(-1)
    term = torch.as_tensor(data["next", "terminated"]).numpy().reshape(-1)
    trunc = torch.as_tensor(data["next", "truncated"]).numpy().reshape(-1).copy()
    done = torch.as_tensor(data["next", "done"]).numpy().reshape(-1)
    buffers = []
    for i, (a, b) in enumerate(zip(starts, ends)):
        if not done[b - 1]:
            trunc[b - 1] = True  # cut by the end of the recording
        buffers.append(EpisodeBuffer(id=i, observations=np.concatenate([obs[a:b], nxt[b - 1:b]]).astype(obs_space.dtype),
                                     actions=act[a:b].astype(act_space.dtype), rewards=rew[a:b].astype(np.float64).tolist(),
                                     terminations=term[a:b].tolist(), truncations=trunc[a:b].tolist()))
    previous = os.environ.get("MINARI_DATASETS_PATH")
    if out_dir is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(Path(out_dir).resolve())
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=UserWarning, module="minari")  # its advice to add an e-mail, permalink, eval env
            made = minari.create_dataset_from_buffers(
                dataset_id, buffers, env=gym_id, algorithm_name=str(info.get("demonstrator")), author="unified (mode=record)",
                description=f"Recorded by unified from {info.get('checkpoint')} on {gym_id}, seed {info.get('seed')}, {len(demos)} interactions",
                data_format="hdf5", jpeg_encoding=False)  # no JPEG: Minari's default encoding of images is lossy
        return Path(made.spec.data_path).parent
    except ValueError as err:  # e.g. the id is malformed or already taken (Minari never overwrites either)
        raise UserError(f"Minari refused {dataset_id!r}: {str(err).splitlines()[0] if str(err) else type(err).__name__}") from None
    finally:
        if out_dir is not None:
            if previous is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = previous


def _itemsize(dtype: str) -> int:
    t = getattr(torch, dtype, None)
    if not isinstance(t, torch.dtype):
        raise ValueError(f"unknown dtype {dtype!r}")
    return torch.empty((), dtype=t).element_size()
