"""Collection frames/s with collector.workers = 1 (one process) against K worker processes, in one run.

Why: `collector.workers=K` steps env.num_envs / K envs in each of K processes (TorchRL's
MultiSyncCollector, through `Collector(backend="process", num_collectors=K, sync=True)`), for
simulators whose step costs more CPU than the policy. Whether that pays depends on the cores free
and on how much work one batch holds against the per-batch cost of the processes (a message to each
worker, the weights pushed to shared memory, the worker's batch copied back). This times what
training sees: `Experiment.make_collector()` of a preset, its own (untrained) collection policy,
the weights pushed before every batch as in training, no random phase (off-policy: algo.learning_starts=0).

Each case builds one collector per K, warms each up, then times slices of about --frames frames,
the K interleaved (the order reversed every other round, so a drift of the machine's load biases
none); a figure is the median of --repeats slices, a ratio the median over rounds of that round's
slice against the workers=1 slice of the same round.

    .venv/bin/python scripts/bench_collectors.py --markdown            # ~3-5 minutes on 2 cores
    .venv/bin/python scripts/bench_collectors.py --quick               # a smoke run: seconds per case
    .venv/bin/python scripts/bench_collectors.py --workers 1 2 --cases halfcheetah_16x16
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Optional

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # scripts/timing.py

from timing import interleaved, ratio  # noqa: E402

# name: (what it is, the overrides of its config); env.num_envs must be a multiple of every K measured
CASES = {
    "cartpole_ppo": ("native batched-torch CartPole, PPO preset: 16 envs x 128 steps", ["experiment=cartpole_ppo"]),
    "halfcheetah_16x16": ("gymnasium HalfCheetah-v5 (MuJoCo), SAC [256, 256] policy: 16 envs x 16 steps",
                          ["experiment=halfcheetah_sac", "env.num_envs=16", "algo.steps_per_batch=16", "algo.learning_starts=0"]),
    "dmc_cheetah_x8": ("dm_control cheetah-run, 8 physics steps per action (a CPU-heavier step), SAC [256, 256] policy: 16 envs x 16 steps",
                       ["experiment=halfcheetah_sac", "env=dmc", "env.action_repeat=8", "env.num_envs=16", "algo.steps_per_batch=16",
                        "algo.learning_starts=0"]),
    "halfcheetah_sac": ("gymnasium HalfCheetah-v5 (MuJoCo), SAC preset as it trains: 4 envs x 1 step",
                        ["experiment=halfcheetah_sac", "algo.learning_starts=0"]),
}


def bench_case(overrides: list[str], workers: list[int], repeats: int, frames: int, threads: int) -> tuple[dict, int, int]:
    """{K: frames/s slices} of one case; and its env.num_envs and frames per batch."""
    from unified.config.schemas import compose_config
    from unified.loop.experiment import Experiment

    with tempfile.TemporaryDirectory() as tmp:
        collectors = {}
        try:
            for k in workers:
                cfg = compose_config([*overrides, f"collector.workers={k}", f"threads={threads}",
                                      "progress=none"])
                collector = Experiment(cfg, Path(tmp) / f"workers_{k}").make_collector()
                batches = iter(collector)
                collectors[k] = (collector, batches)
                for _ in range(2):  # warm-up: the first reset, the buffers, the first weight push
                    fpb = next(batches).numel()
            per_slice = max(1, -(-frames // fpb))

            def rate_of(k: int) -> float:
                batches = collectors[k][1]
                start, collected = time.perf_counter(), 0
                for _ in range(per_slice):
                    collected += next(batches).numel()
                return collected / (time.perf_counter() - start)

            slices = dict(zip(workers, interleaved(rate_of, workers, repeats)))
        finally:
            for collector, batches in collectors.values():
                batches.close()
                collector.shutdown()
    return slices, cfg.env.num_envs, fpb


def main(argv: Optional[list[str]] = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2, 4], help="K values to measure (1 always: the baseline)")
    parser.add_argument("--repeats", type=int, default=5, help="timed slices per K (rounds)")
    parser.add_argument("--frames", type=int, default=4096, help="frames per timed slice (whole batches)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads of the main process (training's threads=1)")
    parser.add_argument("--markdown", action="store_true", help="print the table as markdown (docs/performance.md)")
    parser.add_argument("--quick", action="store_true", help="a smoke run: 2 repeats of about 256 frames")
    args = parser.parse_args(argv)
    workers = sorted({1, *args.workers})
    repeats, frames = (2, 256) if args.quick else (args.repeats, args.frames)

    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"Collection frames/s, median of {repeats} interleaved slices of ~{frames} frames; workers=1 is one process; "
          f"{os.cpu_count()} CPUs, load average {load} (1, 5, 15 min) at the start\n")
    header = ["case", "envs x steps", *[f"workers={k} frames/s" for k in workers], *[f"{k} vs 1" for k in workers if k > 1]]
    table = []
    for name in args.cases:
        what, overrides = CASES[name]
        print(f"# {name}: {what}", file=sys.stderr, flush=True)
        slices, num_envs, fpb = bench_case(overrides, workers, repeats, frames, args.threads)
        table.append([name, f"{num_envs} x {fpb // num_envs}", *[f"{statistics.median(slices[k]):,.0f}" for k in workers],
                      *[f"{ratio(slices[k], slices[1]):.2f}x" for k in workers if k > 1]])
        if not args.markdown:
            print("  ".join(table[-1]), flush=True)
    if args.markdown:
        print("| " + " | ".join(header) + " |\n|" + "---|" * len(header))
        for row in table:
            print("| " + " | ".join(row) + " |")
        print()
        for name in args.cases:
            print(f"- {name}: {CASES[name][0]}")
    else:
        print("\n" + "  ".join(header))
        for row in table:
            print("  ".join(row))
    print(f"\nload average at the end: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
