"""A checkpoint's bytes written and seconds, for a SAC 1M-transition buffer and a pixel DQN buffer, at 10%, 50% and
100% fill: (a) a checkpoint after the buffer grew by a fixed number of frames since the previous checkpoint of the
run, and (b) a first checkpoint (no previous one). Also the pixel buffer's resident RAM per transition, and at 1M.

The buffers are filled with batches shaped as the collector makes them ([num_envs, T]), through the checkpoint
format of the code this script runs with: run it on main ("before") and on a later branch ("after").

    .venv/bin/python scripts/bench_checkpoints.py                          # both buffers, 3 repeats
    .venv/bin/python scripts/bench_checkpoints.py --only sac --repeats 1
    .venv/bin/python scripts/bench_checkpoints.py --pixel-capacity 1000000 # where RAM and disk allow it

Bytes written are the bytes this process passed to write() (/proc/self/io wchar) during the checkpoint;
seconds are the median of the repeats, each including its fsyncs.
"""

from __future__ import annotations

import argparse
import gc
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import torch  # noqa: E402
from tensordict import TensorDict  # noqa: E402

from unified.loop import checkpoint as ckpt  # noqa: E402

FILLS = (0.1, 0.5, 1.0)


def written_bytes() -> int:
    with open("/proc/self/io") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith("wchar:"))


def resident_bytes() -> int:
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) * 1024 for line in fh if line.startswith("VmRSS:"))


def make_buffer(capacity: int, frame_stack: int):
    """The buffer the experiment would keep for this data: the code's own factory where it has one, else main's
    TensorDictReplayBuffer over a LazyTensorStorage."""
    try:
        from unified.algorithms.base import replay_buffer_for
    except ImportError:
        from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

        return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity, device="cpu"), batch_size=32)
    return replay_buffer_for(capacity, 32, torch.device("cpu"), frame_stack=frame_stack)


def extend(buffer, batch: TensorDict) -> None:
    """As Algorithm.store_batch: [num_envs, T] rows into the buffer."""
    if getattr(buffer, "takes_streams", False):
        buffer.extend(batch)
    else:
        buffer.extend(batch.reshape(-1))


class SacStream:
    """HalfCheetah-shaped transitions: obs 17 float32, action 6, reward, done flags, next obs."""

    frame_stack = 1

    def __init__(self, num_envs: int, steps: int):
        self.num_envs, self.steps = num_envs, steps
        self.obs = torch.randn(num_envs, 17)

    def batch(self) -> TensorDict:
        n, t = self.num_envs, self.steps
        nxt = torch.randn(n, t, 17)
        obs = torch.cat([self.obs[:, None], nxt[:, :-1]], 1)
        self.obs = nxt[:, -1]
        flags = torch.zeros(n, t, 1, dtype=torch.bool)
        return TensorDict(
            {
                "observation": obs,
                "action": torch.rand(n, t, 6) * 2 - 1,
                "done": flags,
                "terminated": flags,
                "truncated": flags,
                "next": {
                    "observation": nxt,
                    "reward": torch.randn(n, t, 1),
                    "done": flags,
                    "terminated": flags,
                    "truncated": flags,
                },
            },
            batch_size=[n, t],
        )


class PixelStream:
    """Atari-shaped DQN transitions: 84x84 uint8 frames stacked 4 deep (CatFrames' layout, 'same' padding at
    an episode's start), episodes of about 1000 steps, 6 actions."""

    def __init__(self, num_envs: int, steps: int, frame_stack: int = 4, episode: int = 1000):
        self.num_envs, self.steps, self.frame_stack, self.episode = num_envs, steps, frame_stack, episode
        self.generator = torch.Generator().manual_seed(0)
        self.pool = torch.randint(0, 256, (4096, 1, 84, 84), dtype=torch.uint8, generator=self.generator)
        self.stack = self._fresh(num_envs)

    def _frames(self, n: int) -> torch.Tensor:
        return self.pool[torch.randint(0, len(self.pool), (n,), generator=self.generator)]

    def _fresh(self, n: int) -> torch.Tensor:
        return self._frames(n).repeat(1, self.frame_stack, 1, 1)

    def batch(self) -> TensorDict:
        n, t = self.num_envs, self.steps
        obs, nxt = [], []
        done = torch.rand(n, t, 1, generator=self.generator) < 1 / self.episode
        for step in range(t):
            obs.append(self.stack)
            after = torch.cat([self.stack[:, 1:], self._frames(n)], 1)
            nxt.append(after)
            ended = done[:, step, 0]
            self.stack = after.clone()
            if ended.any():
                self.stack[ended] = self._fresh(int(ended.sum()))
        flags = torch.zeros(n, t, 1, dtype=torch.bool)
        return TensorDict(
            {
                "observation": torch.stack(obs, 1),
                "action": torch.randint(0, 6, (n, t)),
                "action_value": torch.randn(n, t, 6),
                "chosen_action_value": torch.randn(n, t, 1),
                "done": flags,
                "terminated": flags,
                "truncated": flags,
                "next": {
                    "observation": torch.stack(nxt, 1),
                    "reward": torch.randn(n, t, 1),
                    "done": done,
                    "terminated": done,
                    "truncated": flags,
                },
            },
            batch_size=[n, t],
        )


def fill_to(buffer, stream, rows: int) -> None:
    """Extends until the buffer holds `rows` more transitions (in whole batches)."""
    per = stream.num_envs * stream.steps
    for _ in range(-(-rows // per)):
        extend(buffer, stream.batch())


def timed_save(run_dir: Path, frames: int, buffer) -> tuple[int, float]:
    before, start = written_bytes(), time.perf_counter()
    ckpt.save_checkpoint(run_dir, frames, {"bench": True}, {"frames": frames}, {"replay": buffer}, keep=2)
    return written_bytes() - before, time.perf_counter() - start


def storage_bytes(buffer) -> int:
    """Bytes of the tensors the buffer's storage holds."""
    storage = buffer.storage
    nbytes = getattr(storage, "nbytes", None)
    if callable(nbytes):
        return int(nbytes())
    return sum(v.numel() * v.element_size() for v in storage._storage.values(True, True))


def bench(name: str, capacity: int, stream, delta: int, repeats: int, root: Path) -> list[dict]:
    buffer = make_buffer(capacity, stream.frame_stack)
    out = []
    for fill in FILLS:
        target = int(capacity * fill)
        fill_to(buffer, stream, target - len(buffer))
        frames, filled = buffer.writer._write_count, len(buffer)
        firsts = []
        for i in range(repeats):
            run_dir = root / f"{name}-first-{fill}-{i}"
            firsts.append(timed_save(run_dir, frames, buffer))
            shutil.rmtree(run_dir)
        # (a): a run whose previous checkpoint came `delta` frames ago
        run_dir = root / f"{name}-run-{fill}"
        timed_save(run_dir, frames, buffer)
        incremental = []
        for i in range(repeats):
            fill_to(buffer, stream, delta)
            incremental.append(timed_save(run_dir, buffer.writer._write_count, buffer))
        shutil.rmtree(run_dir)
        row = {
            "buffer": name,
            "fill": fill,
            "rows": filled,
            "delta": delta,
            "incremental_bytes": statistics.median(b for b, _ in incremental),
            "incremental_seconds": statistics.median(s for _, s in incremental),
            "first_bytes": statistics.median(b for b, _ in firsts),
            "first_seconds": statistics.median(s for _, s in firsts),
        }
        print(
            f"# {name} {fill:.0%} ({row['rows']} rows): +{delta} frames {row['incremental_bytes'] / 1e6:.1f} MB "
            f"{row['incremental_seconds']:.2f} s; first {row['first_bytes'] / 1e6:.1f} MB {row['first_seconds']:.2f} s",
            file=sys.stderr,
            flush=True,
        )
        out.append(row)
    if isinstance(stream, PixelStream):
        per_row = storage_bytes(buffer) / len(buffer)
        out.append({"buffer": name, "storage_bytes_per_transition": per_row, "resident_bytes": resident_bytes()})
        print(
            f"# {name}: storage {per_row:.0f} bytes per transition, {per_row * 1e6 / 2**30:.2f} GiB at 1M; "
            f"process resident {resident_bytes() / 2**30:.2f} GiB",
            file=sys.stderr,
        )
    del buffer
    gc.collect()
    return out


def table(rows: list[dict]) -> str:
    lines = [
        "| buffer | fill | rows | after +frames: MB | s | first checkpoint: MB | s |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "fill" in r:
            lines.append(
                f"| {r['buffer']} | {r['fill']:.0%} | {r['rows']} | +{r['delta']}: {r['incremental_bytes'] / 1e6:.1f} "
                f"| {r['incremental_seconds']:.2f} | {r['first_bytes'] / 1e6:.1f} | {r['first_seconds']:.2f} |"
            )
    for r in rows:
        if "storage_bytes_per_transition" in r:
            per = r["storage_bytes_per_transition"]
            gib = per * 1e6 / 2**30
            lines.append(f"\n{r['buffer']}: {per:.0f} bytes per transition in storage, {gib:.2f} GiB at 1M")
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=["sac", "pixel"], default=None)
    parser.add_argument("--sac-capacity", type=int, default=1_000_000)
    parser.add_argument("--pixel-capacity", type=int, default=100_000)
    parser.add_argument("--sac-delta", type=int, default=10_000, help="frames between the two checkpoints of (a)")
    parser.add_argument("--pixel-delta", type=int, default=5_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--dir", type=Path, default=None, help="where the checkpoints go (default: a temp folder)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    root = Path(tempfile.mkdtemp(prefix="bench-ckpt-", dir=args.dir))
    rows = []
    try:
        if args.only in (None, "sac"):
            rows += bench("sac", args.sac_capacity, SacStream(8, 128), args.sac_delta, args.repeats, root)
        if args.only in (None, "pixel"):
            rows += bench("pixel", args.pixel_capacity, PixelStream(8, 32), args.pixel_delta, args.repeats, root)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    print(table(rows))


if __name__ == "__main__":
    main()
