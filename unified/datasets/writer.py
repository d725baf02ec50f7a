"""Writing a dataset: `record_demonstrations` rolls a policy out greedily into RUN_DIR/dataset
through a `DatasetWriter` (memory-mapped, in a temporary folder renamed into place when whole)."""

from __future__ import annotations

import errno
import json
import math
import os
import re
import shutil
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase

from unified.common.durable_io import fsync_path
from unified.common.errors import UserError
from unified.common.locks import acquire
from unified.datasets.format import (
    DATA,
    DATASET_DIR,
    EPISODE_KEY,
    FORMAT,
    INFO,
    STATS_JSON,
    STATS_MD,
    TRANSITION_KEYS,
    VERSION,
    describe_observation,
    statistics,
    statistics_table,
)
from unified.envs.normalization import RAW_OBSERVATION


class DatasetWriter:
    """Fills a pre-allocated memory-mapped dataset of N streams x T steps, chunk by chunk, in a
    temporary folder; `finish()` adds episode ids, statistics and dataset.json, then renames the
    folder into place. Nothing is ever written over an existing dataset."""

    def __init__(
        self,
        parent: Path,
        num_envs: int,
        steps: int,
        first_chunk: TensorDictBase,
        info: dict,
        observation_keys: tuple[str, ...] = ("observation",),
    ):
        self.final = Path(parent) / DATASET_DIR
        self.lock = acquire(parent)  # one recording into a folder at a time (the run's own lock, when it holds it)
        try:
            if self.final.exists() or self.final.is_symlink():
                raise UserError(
                    f"{self.final} already exists; record into another run folder (datasets are never overwritten)"
                )
            _remove_leftovers(Path(parent))  # what a killed recording left; no other writer runs here (the lock)
            self.num_envs, self.steps, self.info = num_envs, steps, dict(info)
            self.observation_keys = tuple(observation_keys)  # each recorded now and next (dict observations)
            self.tmp = Path(parent) / f".{DATASET_DIR}.tmp{os.getpid()}"
            self.tmp.mkdir(parents=True)
        except BaseException:
            self.lock.release()
            raise
        try:
            row = _transitions(first_chunk, self.observation_keys)[0, 0]
            row.set(EPISODE_KEY, torch.zeros((), dtype=torch.int64))
            # contentless files of the final size, filled in place (datasets larger than RAM are fine)
            self.data = row.expand(num_envs * steps).memmap_like(self.tmp / DATA)
            for file in sorted((self.tmp / DATA).rglob("*.memmap")):
                _reserve(file, self.final)
        except BaseException:
            self.abort()  # nothing of a recording that could not start stays behind
            raise
        self._grid = self.data.view(num_envs, steps)
        self.written = 0

    def write(self, chunk: TensorDictBase) -> None:
        """One collected batch [N, t]; the part past T steps is dropped."""
        t = min(chunk.shape[-1], self.steps - self.written)
        if t <= 0:
            return
        self._grid[:, self.written : self.written + t].update_(_transitions(chunk, self.observation_keys)[:, :t])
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
        fields = {
            _key_name(k): {"shape": list(v.shape), "dtype": str(v.dtype).replace("torch.", "")}
            for k, v in self.data.items(include_nested=True, leaves_only=True)
        }
        info = {
            "format": FORMAT,
            "version": VERSION,
            **self.info,
            "frames": self.num_envs * self.steps,
            "num_envs": self.num_envs,
            "steps_per_env": self.steps,
            "episodes": offset,
            "complete_episodes": stats["episodes"]["count"],
            "fields": fields,
            "layout": "stream-major",
        }
        table = statistics_table(stats, info.get("demonstrator", "?"), info.get("env", "?"))
        (self.tmp / STATS_JSON).write_text(json.dumps(stats, indent=2))
        (self.tmp / STATS_MD).write_text(
            f"# Demonstrations: {info.get('env')} by {info.get('demonstrator')}\n\n{table}\n"
        )
        (self.tmp / INFO).write_text(json.dumps(info, indent=2))  # last: a folder without it is no dataset
        del self._grid, self.data  # release the memory maps before the rename
        _fsync_tree(self.tmp)
        try:
            os.rename(self.tmp, self.final)  # fails when the target appeared meanwhile: never replaces one
        except OSError:
            raise UserError(f"{self.final} appeared while recording; the new dataset stays in {self.tmp}") from None
        fsync_path(self.final.parent)
        self._unlock()
        return self.final, {**stats, "table": table}

    def abort(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)
        self._unlock()

    def _unlock(self) -> None:
        lock, self.lock = self.lock, None
        if lock is not None:
            lock.release()


_LEFTOVER = re.compile(r"\." + DATASET_DIR + r"\.tmp[0-9]+")  # DatasetWriter's temporary folder, any pid


def _remove_leftovers(parent: Path) -> None:
    """Removes the temporary dataset folders of recordings killed in `parent` (real folders only, never a link)."""
    for entry in parent.iterdir():
        if _LEFTOVER.fullmatch(entry.name) and not entry.is_symlink() and entry.is_dir():
            shutil.rmtree(entry)


NO_FALLOCATE = (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS)  # file systems that cannot allocate ahead


def _reserve(file: Path, dataset: Path) -> None:
    """Allocates the disk blocks of a memory-mapped file created sparse: a write into a mapped page that the
    disk has no room for is a SIGBUS (the process dies without a word), while this is an OSError(ENOSPC)
    naming the dataset before any row is written. Where the file system cannot allocate ahead, zeros are
    written instead (plain writes: a full disk is an OSError there too)."""
    size = file.stat().st_size
    if not size:
        return
    fd = os.open(file, os.O_RDWR)
    try:
        try:
            if not hasattr(os, "posix_fallocate"):  # e.g. macOS
                raise OSError(errno.ENOSYS, "posix_fallocate is not available")
            os.posix_fallocate(fd, 0, size)
        except OSError as err:
            if err.errno not in NO_FALLOCATE:
                raise
            zeros, done = bytes(min(size, 1 << 20)), 0
            while done < size:
                done += os.pwrite(fd, zeros[: size - done], done)
    except OSError as err:
        raise OSError(err.errno, err.strerror, str(dataset)) from None
    finally:
        os.close(fd)


def _transitions(batch: TensorDictBase, observation_keys: tuple[str, ...] = ("observation",)) -> TensorDict:
    """The dataset's fields of a collector batch; terminated/truncated filled in when an env lacks them. Dict
    observations: every key of `observation_keys` besides "observation", now and next, after the standard fields."""
    out = TensorDict({}, batch_size=batch.shape, device=torch.device("cpu"))
    nxt = batch.get("next")
    done = nxt.get("done")
    terminated = nxt.get("terminated", None)
    truncated = nxt.get("truncated", None)
    terminated = done.clone() if terminated is None else terminated
    truncated = (done & ~terminated) if truncated is None else truncated
    # env.normalize_obs: the env's own observations are recorded (a dataset describes the env, not one policy's view)
    raw = RAW_OBSERVATION in batch.keys() and (("next", RAW_OBSERVATION) in batch.keys(True))
    for key in TRANSITION_KEYS:
        value = {("next", "terminated"): terminated, ("next", "truncated"): truncated}.get(key)
        if raw and key in ("observation", ("next", "observation")):
            value = batch.get(RAW_OBSERVATION if key == "observation" else ("next", RAW_OBSERVATION))
        out.set(key, (batch.get(key) if value is None else value).cpu())
    for key in observation_keys:
        if key != "observation":
            out.set(key, batch.get(key).cpu())
            out.set(("next", key), batch.get(("next", key)).cpu())
    return out


def _key_name(key) -> str:
    return "/".join(key) if isinstance(key, tuple) else key


def _fsync_tree(root: Path) -> None:
    for dirpath, _, files in os.walk(root):
        for name in files:
            fsync_path(Path(dirpath) / name)
        fsync_path(Path(dirpath))


CHUNK_BYTES = 64 << 20  # about this much of the dataset is held in memory at once while recording


def record_demonstrations(
    env, policy, frames: int, run_dir: Path, info: dict, window: int, device: torch.device, progress=None
) -> dict:
    """Rolls `policy` out greedily (as in evaluation: deterministic actions, dropout off) on
    `env` (N copies, auto-reset) for ceil(frames / N) steps per copy, into RUN_DIR/dataset."""
    from torchrl.collectors import Collector
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from unified.envs.base import stored_observation_keys

    n = env.batch_size.numel()
    steps = -(-frames // n)
    keys = stored_observation_keys(env)
    specs = [env.observation_spec[key] for key in keys]
    row_bytes = sum(2 * math.prod(s.shape[len(env.batch_size) :]) * s.dtype.itemsize for s in specs) + 64
    if keys != ("observation",):  # dict observations: each recorded key described (the loader checks them)
        info = {
            **info,
            "observations": {
                key: describe_observation(spec.shape[len(env.batch_size) :], spec.dtype)
                for key, spec in zip(keys, specs)
            },
        }
    chunk = max(1, min(steps, CHUNK_BYTES // (n * row_bytes)))
    was_training = policy.training
    policy.eval()
    collector = Collector(
        env,
        policy,
        frames_per_batch=n * chunk,
        total_frames=-1,
        device=device,
        exploration_type=ExplorationType.DETERMINISTIC,
        auto_register_policy_transforms=False,
        trust_policy=True,
        track_traj_ids=False,
    )
    writer = None
    try:
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            for batch in collector:
                batch = batch.reshape(n, -1)
                if writer is None:
                    writer = DatasetWriter(run_dir, n, steps, batch, info, keys)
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
    return {
        "mode": "record",
        "dataset": str(path),
        "frames": n * steps,
        "statistics": {k: v for k, v in stats.items() if k != "table"},
        "table": stats["table"],
    }
