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

`--lean` measures something else, in one process: unified.fast.collector.LeanCollector (what
`make_collector` picks with fast=true) against TorchRL's `Collector` (what it picks with fast=false or
for an env LeanCollector does not take) and raw gymnasium (`make_vec` sync, SAME_STEP autoreset), on
gymnasium CartPole-v1 (PPO's policy, 32 steps per batch) and HalfCheetah-v5 (the SAC preset's [256, 256]
policy, one step per batch, as SAC trains) at N = 1 and 16 envs, each with the policy acting and with
random actions (the random phase: `init_random_frames`), where LeanCollector is also timed as training
runs it, in batches of up to RANDOM_PHASE_FRAMES frames. "raw" with a policy is the shortest Python loop:
observation to tensor, the same policy module, action to numpy, `step`; random: pre-drawn actions. All
run interleaved (the order reversed every other round); ratios are medians over rounds.

    .venv/bin/python scripts/bench_collectors.py --lean --markdown     # ~3 minutes on 2 cores
    .venv/bin/python scripts/bench_collectors.py --lean --quick

`--random-phase` times whole training runs that are all random phase (the SAC HalfCheetah preset, one
frame per batch, algo.learning_starts = train.frames = 4000) on the training clock: TorchRL's Collector,
LeanCollector one batch at a time, and LeanCollector with the random phase in large batches (training's).

    .venv/bin/python scripts/bench_collectors.py --random-phase --sizes 1 4   # ~2 minutes on 2 cores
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
    "halfcheetah_16x16": (
        "gymnasium HalfCheetah-v5 (MuJoCo), SAC [256, 256] policy: 16 envs x 16 steps",
        ["experiment=halfcheetah_sac", "env.num_envs=16", "algo.steps_per_batch=16", "algo.learning_starts=0"],
    ),
    "dmc_cheetah_x8": (
        "dm_control cheetah-run, 8 physics steps per action (a CPU-heavier step), SAC [256, 256] policy: "
        "16 envs x 16 steps",
        [
            "experiment=halfcheetah_sac",
            "env=dmc",
            "env.action_repeat=8",
            "env.num_envs=16",
            "algo.steps_per_batch=16",
            "algo.learning_starts=0",
        ],
    ),
    "halfcheetah_sac": (
        "gymnasium HalfCheetah-v5 (MuJoCo), SAC preset as it trains: 4 envs x 1 step",
        ["experiment=halfcheetah_sac", "algo.learning_starts=0"],
    ),
}


def bench_case(
    overrides: list[str], workers: list[int], repeats: int, frames: int, threads: int
) -> tuple[dict, int, int]:
    """{K: frames/s slices} of one case; and its env.num_envs and frames per batch."""
    from unified.config.schemas import compose_config
    from unified.loop.experiment import Experiment

    with tempfile.TemporaryDirectory() as tmp:
        collectors = {}
        try:
            for k in workers:
                cfg = compose_config([*overrides, f"collector.workers={k}", f"threads={threads}", "progress=none"])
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


# --lean: name -> (the preset's overrides, its policy's label); LeanCollector vs TorchRL's Collector vs raw gymnasium
LEAN_CASES = {
    "CartPole-v1": (["env=gym", "env.id=CartPole-v1", "algo=ppo"], "PPO [64, 64]"),
    "HalfCheetah-v5": (["experiment=halfcheetah_sac"], "SAC [256, 256]"),
}
LEAN_MEMBERS = ("raw", "torchrl", "lean")  # random actions add "phase": LeanCollector's random phase in large batches


def lean_members(overrides: list[str], num_envs: int, random: bool, threads: int, tmp: Path) -> dict:
    """{member: one slice's runner(frames) -> frames/s} for one case: raw gymnasium, TorchRL's Collector and
    LeanCollector over the same preset's env and untrained collection policy (each its own env); with random
    actions also "phase", LeanCollector with the batches of up to RANDOM_PHASE_FRAMES frames training uses."""
    import gymnasium
    import torch
    from tensordict import TensorDict
    from torchrl.collectors import Collector
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from unified.config.schemas import compose_config
    from unified.fast.collector import RANDOM_PHASE_FRAMES, LeanCollector
    from unified.loop.experiment import Experiment

    cfg = compose_config([*overrides, f"env.num_envs={num_envs}", f"threads={threads}", "progress=none"])
    runners, experiments = {}, []
    for name in ("torchrl", "lean", *(["phase"] if random else [])):
        experiment = Experiment(cfg, tmp / name)
        experiments.append(experiment)
        frames_per_batch = experiment.algo.frames_per_batch(num_envs)
        kwargs = dict(
            frames_per_batch=frames_per_batch,
            total_frames=-1,
            init_random_frames=10**12 if random else 0,
            device=experiment.device,
            auto_register_policy_transforms=False,
            trust_policy=True,
            track_traj_ids=False,
        )  # make_collector's arguments
        if name == "torchrl":
            collector = Collector(experiment.env, experiment.algo.collect_policy, **kwargs)
        else:
            assert LeanCollector.takes(experiment.env, experiment.algo.collect_policy)
            phase = RANDOM_PHASE_FRAMES if name == "phase" else 0
            collector = LeanCollector(
                experiment.env, experiment.algo.collect_policy, **kwargs, random_phase_frames=phase
            )
        batches = iter(collector)
        for _ in range(3):  # warm-up
            next(batches)

        def run(frames: int, batches=batches) -> float:
            start, collected = time.perf_counter(), 0
            while collected < frames:
                collected += next(batches).numel()
            return collected / (time.perf_counter() - start)

        runners[name] = run

    env_id = cfg.env.id
    vec = gymnasium.make_vec(
        env_id,
        num_envs=num_envs,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP},
    )
    obs, _ = vec.reset(seed=0)
    vec.action_space.seed(0)
    actions = [vec.action_space.sample() for _ in range(64)]  # drawing them is not what is measured
    policy, state = experiments[0].algo.collect_policy, {"obs": obs}

    def raw(frames: int) -> float:
        steps = max(1, -(-frames // num_envs))
        start = time.perf_counter()
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            for i in range(steps):
                if random:
                    action = actions[i % 64]
                else:  # the shortest loop with this policy: observation to tensor, the policy, action to numpy
                    td = TensorDict({"observation": torch.from_numpy(state["obs"]).float()}, batch_size=[num_envs])
                    action = policy(td)["action"].numpy()
                state["obs"] = vec.step(action)[0]
        return steps * num_envs / (time.perf_counter() - start)

    runners["raw"] = raw
    return runners


def bench_lean(sizes: list[int], repeats: int, frames: int, threads: int, markdown: bool) -> None:
    import torch

    torch.set_num_threads(threads)
    header = [
        "env (policy)",
        "N",
        "actions",
        "raw frames/s",
        "TorchRL Collector frames/s",
        "LeanCollector frames/s",
        "lean vs TorchRL",
        "TorchRL vs raw",
        "lean vs raw",
        "random phase batches frames/s",
        "vs TorchRL",
    ]
    table = []
    for name, (overrides, label) in LEAN_CASES.items():
        for num_envs in sizes:
            for random in (False, True):
                with tempfile.TemporaryDirectory() as tmp:
                    runners = lean_members(overrides, num_envs, random, threads, Path(tmp))
                    members = [*LEAN_MEMBERS, *(["phase"] if random else [])]
                    slices = dict(zip(members, interleaved(lambda member: runners[member](frames), members, repeats)))
                raw, torchrl, lean, phase = (slices.get(m) for m in (*LEAN_MEMBERS, "phase"))
                row = [
                    f"{name} ({label})",
                    str(num_envs),
                    "random" if random else "policy",
                    *(f"{statistics.median(x):,.0f}" for x in (raw, torchrl, lean)),
                    f"{ratio(lean, torchrl):.2f}x",
                    f"{ratio(torchrl, raw):.2f}x",
                    f"{ratio(lean, raw):.2f}x",
                    *((f"{statistics.median(phase):,.0f}", f"{ratio(phase, torchrl):.2f}x") if phase else ("-", "-")),
                ]
                table.append(row)
                if not markdown:
                    print("  ".join(row), flush=True)
    if markdown:
        print("| " + " | ".join(header) + " |\n|" + "---|" * len(header))
        for row in table:
            print("| " + " | ".join(row) + " |")
    else:
        print("\n" + "  ".join(header))
        for row in table:
            print("  ".join(row))


def bench_random_phase(sizes: list[int], repeats: int, frames: int) -> None:
    """Training-clock frames/s of runs that are all random phase, the three collections interleaved."""
    from unittest import mock

    from unified.config.schemas import compose_config
    from unified.fast import collector as lean
    from unified.loop.experiment import Experiment

    def run(mode: str, overrides: list[str]) -> float:
        with (
            tempfile.TemporaryDirectory() as tmp,
            mock.patch.object(lean, "RANDOM_PHASE_FRAMES", 0 if mode == "lean, one at a time" else 1000),
        ):
            if mode == "TorchRL Collector":
                mock.patch.object(lean.LeanCollector, "takes", classmethod(lambda cls, env, policy=None: False)).start()
            try:
                summary = Experiment(compose_config(overrides), Path(tmp)).train()
            finally:
                mock.patch.stopall()
        return summary["frames"] / summary["seconds"]

    modes = ["TorchRL Collector", "lean, one at a time", "lean, large batches"]
    header = ["N", *(f"{m} frames/s" for m in modes), *(f"{m} vs TorchRL" for m in modes[1:])]
    print("| " + " | ".join(header) + " |\n|" + "---|" * len(header))
    for num_envs in sizes:
        overrides = [
            "experiment=halfcheetah_sac",
            f"env.num_envs={num_envs}",
            f"algo.learning_starts={frames}",
            f"train.frames={frames}",
            "train.seconds=null",
            "eval.every=0",
            "checkpoint.every=100000000",
            "metrics.window=1000",
            "progress=none",
        ]
        slices = interleaved(lambda mode: run(mode, overrides), modes, repeats)
        print(
            f"| {num_envs} | "
            + " | ".join(f"{statistics.median(x):,.0f}" for x in slices)
            + " | "
            + " | ".join(f"{ratio(x, slices[0]):.2f}x" for x in slices[1:])
            + " |",
            flush=True,
        )


def main(argv: Optional[list[str]] = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", choices=list(CASES), default=list(CASES))
    parser.add_argument(
        "--workers", type=int, nargs="+", default=[1, 2, 4], help="K values to measure (1 always: the baseline)"
    )
    parser.add_argument("--repeats", type=int, default=5, help="timed slices per K (rounds)")
    parser.add_argument("--frames", type=int, default=4096, help="frames per timed slice (whole batches)")
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads of the main process (training's threads=1)"
    )
    parser.add_argument("--markdown", action="store_true", help="print the table as markdown (docs/performance.md)")
    parser.add_argument("--quick", action="store_true", help="a smoke run: 2 repeats of about 256 frames")
    parser.add_argument("--lean", action="store_true", help="LeanCollector vs TorchRL's Collector vs raw gymnasium")
    parser.add_argument("--sizes", type=int, nargs="+", help="env copies: --lean 1 16, --random-phase 1 4 by default")
    parser.add_argument("--random-phase", action="store_true", help="whole runs of random phase, one frame per batch")
    args = parser.parse_args(argv)
    workers = sorted({1, *args.workers})
    repeats, frames = (2, 256) if args.quick else (args.repeats, args.frames)

    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    if args.random_phase:
        runs, frames = (2, 1000) if args.quick else (min(args.repeats, 3), 4000)
        print(
            f"Training-clock frames/s of runs that are all random phase, median of {runs} interleaved runs; "
            f"{os.cpu_count()} CPUs, load average {load} (1, 5, 15 min) at the start\n"
        )
        bench_random_phase(args.sizes or [1, 4], runs, frames)
        print(f"\nload average at the end: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
        return
    if args.lean:
        frames = 256 if args.quick else min(args.frames, 2048)
        print(
            f"Collection frames/s, median of {repeats} interleaved slices of ~{frames} frames, one process; "
            f"{os.cpu_count()} CPUs, load average {load} (1, 5, 15 min) at the start\n"
        )
        bench_lean(args.sizes or [1, 16], repeats, frames, args.threads, args.markdown)
        print(f"\nload average at the end: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
        return
    print(
        f"Collection frames/s, median of {repeats} interleaved slices of ~{frames} frames; workers=1 is one process; "
        f"{os.cpu_count()} CPUs, load average {load} (1, 5, 15 min) at the start\n"
    )
    header = [
        "case",
        "envs x steps",
        *[f"workers={k} frames/s" for k in workers],
        *[f"{k} vs 1" for k in workers if k > 1],
    ]
    table = []
    for name in args.cases:
        what, overrides = CASES[name]
        print(f"# {name}: {what}", file=sys.stderr, flush=True)
        slices, num_envs, fpb = bench_case(overrides, workers, repeats, frames, args.threads)
        table.append(
            [
                name,
                f"{num_envs} x {fpb // num_envs}",
                *[f"{statistics.median(slices[k]):,.0f}" for k in workers],
                *[f"{ratio(slices[k], slices[1]):.2f}x" for k in workers if k > 1],
            ]
        )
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
