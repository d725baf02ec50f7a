"""The GPU path against the CPU, same runs: Catch PPO training frames/s with 1024 envs, and HalfCheetah SAC
updates/s (replay sample, losses, backward, Adam, soft target update) at batch 256 and 1024.

Each row runs on every device asked for (default: cuda when torch sees one, and cpu) and gives the
ratio to the CPU's. A device that is not there is named in the table's notes, never silently left out.
scripts/gpu_check.sh runs this after the tests marked cuda; docs/benchmarks.md keeps the table with
the card that gave it.

    .venv/bin/python scripts/bench_gpu.py --markdown                 # on a GPU machine: a few minutes
    .venv/bin/python scripts/bench_gpu.py --devices cpu --quick      # seconds: every row, tiny budgets
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Optional

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # scripts/bench_updates.py

import torch  # noqa: E402
from bench_updates import fill_buffer, time_slice, update_of  # noqa: E402

from unified.config.schemas import compose_config  # noqa: E402
from unified.loop.experiment import Experiment  # noqa: E402
from unified.loop.launch import run_experiment  # noqa: E402

CATCH = [
    "experiment=thesis_catch_ppo_tuned",
    "env.num_envs=1024",
    "algo.steps_per_batch=16",
    "eval.every=0",
    "checkpoint.every=1000000000",
    "progress=none",
]
SAC = ["experiment=halfcheetah_sac", "progress=none"]


def catch_frames_per_second(device: str, batches: int) -> float:
    """Training frames/s (collection and updates, the run's own clock) of Catch PPO with 1024 envs."""
    cfg = compose_config([*CATCH, f"device={device}"])
    frames = batches * cfg.env.num_envs * cfg.algo.steps_per_batch
    with tempfile.TemporaryDirectory() as folder:
        summary = run_experiment(
            compose_config([*CATCH, f"device={device}", f"train.frames={frames}"]), Path(folder) / "run"
        )
    return summary["frames"] / summary["seconds"]


def sac_updates_per_second(device: str, batch_size: int, updates: int, repeats: int) -> float:
    """Median updates/s over `repeats` slices of `updates` updates, after a warm-up slice."""
    with tempfile.TemporaryDirectory() as folder:
        experiment = Experiment(
            compose_config([*SAC, f"device={device}", f"algo.batch_size={batch_size}"]), Path(folder) / "run"
        )
        fill_buffer(experiment)
        step, buffer = update_of(experiment.algo), experiment.replay_buffer

        def sample():
            return buffer.sample(batch_size)

        time_slice(step, sample, max(1, updates // 5))  # warm-up: allocator, kernels, Adam's state
        return 1e3 / statistics.median(time_slice(step, sample, updates) for _ in range(repeats))


def main(argv: Optional[list[str]] = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--devices", nargs="+", choices=["cuda", "cpu"], default=None, help="default: cuda (when there is one) and cpu"
    )
    parser.add_argument("--batches", type=int, default=4, help="Catch PPO: collected batches per run")
    parser.add_argument("--updates", type=int, default=50, help="SAC: updates per timed slice")
    parser.add_argument("--repeats", type=int, default=5, help="SAC: timed slices (the median is reported)")
    parser.add_argument("--quick", action="store_true", help="a smoke run: 1 batch, 3 updates x 2 slices")
    parser.add_argument("--markdown", action="store_true", help="print the table as markdown")
    args = parser.parse_args(argv)
    if args.quick:
        args.batches, args.updates, args.repeats = 1, 3, 2
    if min(args.batches, args.updates, args.repeats) < 1:
        parser.error("--batches, --updates and --repeats must be positive")
    devices = args.devices or (["cuda", "cpu"] if torch.cuda.is_available() else ["cpu"])
    notes = [] if "cuda" in devices else ["cuda: not measured (torch sees no CUDA device here)"]
    if "cuda" in devices and not torch.cuda.is_available():
        print("bench_gpu: --devices cuda, but torch sees no CUDA device here", file=sys.stderr)
        sys.exit(2)
    torch.set_num_threads(1)  # the CPU rows as training runs them (threads=1)

    rows = [
        (
            "Catch PPO, 1024 envs x 16 steps a batch: training frames/s",
            {d: catch_frames_per_second(d, args.batches) for d in devices},
        )
    ]
    for batch_size in (256, 1024):
        rows.append(
            (
                f"HalfCheetah SAC, batch {batch_size}: updates/s",
                {d: sac_updates_per_second(d, batch_size, args.updates, args.repeats) for d in devices},
            )
        )
    card = torch.cuda.get_device_name(0) if "cuda" in devices else "none"
    if args.markdown:
        print(f"GPU: {card}; CPU: {torch.get_num_threads()} torch thread\n")
        print("| row | " + " | ".join(devices) + (" | cuda / cpu |" if len(devices) == 2 else " |"))
        print("|---|" + "---|" * (len(devices) + (len(devices) == 2)))
        for name, by_device in rows:
            ratio = f" {by_device['cuda'] / by_device['cpu']:.2f}x |" if len(devices) == 2 else ""
            print(f"| {name} | " + " | ".join(f"{by_device[d]:,.0f}" for d in devices) + f" |{ratio}")
    else:
        for name, by_device in rows:
            print(f"{name:45s} " + "  ".join(f"{d} {by_device[d]:,.0f}" for d in devices))
    for note in notes:
        print(f"\nnote: {note}")


if __name__ == "__main__":
    main()
