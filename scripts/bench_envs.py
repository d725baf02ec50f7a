"""Env throughput: frames/s of every env at N = 1, 16, 256 copies per step call, in one run.

Why: on 2 CPU cores the per-step cost of the TorchRL path, not the simulator, often sets the
training speed (Collector(GymEnv(CartPole)) steps many times slower than raw gymnasium). This
measures what training sees, a `torchrl.collectors.Collector` with a random policy over our
adapter ("ours"), and, where a raw counterpart exists, the simulator stepped directly with random
actions ("raw": gymnasium `make_vec` sync, or N dm_control envs in a loop), so the overhead is
the ratio of the two. Each number is the median of 3 repeats of a fixed wall-clock slice.

    .venv/bin/python scripts/bench_envs.py            # ~2-4 minutes on 2 cores
    .venv/bin/python scripts/bench_envs.py --quick    # ~30 s: shorter slices, N = 1 and 16

Native envs (batched torch / MuJoCo rollout): cartpole, catch, driving, ballbalance (those
registered). Raw vs ours: gymnasium CartPole-v1 and HalfCheetah-v5, dm_control cheetah-run.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from typing import Callable, Optional

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from torchrl.collectors import Collector  # noqa: E402
from torchrl.envs.utils import RandomPolicy  # noqa: E402

from unified.envs import ENVS  # noqa: E402
from unified.envs.dmc import DMCConfig, load_task  # noqa: E402
from unified.envs.gym import GymConfig  # noqa: E402

NATIVE = ("cartpole", "catch", "driving", "ballbalance")
STEPS_PER_BATCH = 32  # env steps per env in one collected batch (PPO's default)
CPU = torch.device("cpu")


def median_rate(run_slice: Callable[[float], int], seconds: float, repeats: int = 3) -> float:
    """Median frames/s over `repeats` slices; `run_slice(seconds)` returns the frames it stepped."""
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        frames = run_slice(seconds)
        rates.append(frames / (time.perf_counter() - start))
    return statistics.median(rates)


def collector_rate(env, num_envs: int, seconds: float) -> float:
    """Our adapter through a Collector with a random policy (one warm-up batch first)."""
    collector = Collector(
        env, RandomPolicy(env.action_spec), frames_per_batch=num_envs * STEPS_PER_BATCH, total_frames=-1
    )
    batches = iter(collector)
    next(batches)

    def run_slice(budget: float) -> int:
        frames, end = 0, time.perf_counter() + budget
        while time.perf_counter() < end:
            frames += next(batches).numel()
        return frames

    try:
        return median_rate(run_slice, seconds)
    finally:
        collector.shutdown()
        env.close(raise_if_closed=False)


def raw_gym_rate(env_id: str, num_envs: int, seconds: float) -> float:
    vec = gymnasium.make_vec(
        env_id,
        num_envs=num_envs,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP},
    )
    vec.reset(seed=0)
    vec.action_space.seed(0)
    actions = [vec.action_space.sample() for _ in range(64)]  # sampling is not what is measured

    def run_slice(budget: float) -> int:
        steps, end = 0, time.perf_counter() + budget
        while time.perf_counter() < end:
            vec.step(actions[steps % 64])
            steps += 1
        return steps * num_envs

    try:
        return median_rate(run_slice, seconds)
    finally:
        vec.close()


def raw_dmc_rate(domain: str, task: str, num_envs: int, seconds: float) -> float:
    envs = [load_task(domain, task) for _ in range(num_envs)]
    for env in envs:
        env.reset()
    spec = envs[0].action_spec()
    actions = np.random.default_rng(0).uniform(spec.minimum, spec.maximum, size=(64, num_envs, *spec.shape))

    def run_slice(budget: float) -> int:
        steps, end = 0, time.perf_counter() + budget
        while time.perf_counter() < end:
            for i, env in enumerate(envs):
                if env.step(actions[steps % 64, i]).last():
                    env.reset()
            steps += 1
        return steps * num_envs

    try:
        return median_rate(run_slice, seconds)
    finally:
        for env in envs:
            env.close()


def rows(sizes: list[int], seconds: float):
    """(env, N, raw frames/s or None, ours frames/s) for every measured case."""
    for name in NATIVE:
        if name not in ENVS:
            print(f"# {name}: not registered, skipped", file=sys.stderr)
            continue
        entry = ENVS[name]
        for n in sizes:
            env = entry.target(entry.config(), n, CPU)
            env.set_seed(0)
            yield name, n, None, collector_rate(env, n, seconds)
    for env_id in ("CartPole-v1", "HalfCheetah-v5"):
        for n in sizes:
            raw = raw_gym_rate(env_id, n, seconds)
            env = ENVS["gym"].target(GymConfig(id=env_id), n, CPU)
            env.set_seed(0)
            yield f"gym {env_id}", n, raw, collector_rate(env, n, seconds)
    for n in sizes:
        raw = raw_dmc_rate("cheetah", "run", n, seconds)
        env = ENVS["dmc"].target(DMCConfig(domain="cheetah", task="run"), n, CPU)
        env.set_seed(0)
        yield "dmc cheetah-run", n, raw, collector_rate(env, n, seconds)


def fmt(rate: Optional[float]) -> str:
    return "-" if rate is None else f"{rate:,.0f}"


def main(argv: Optional[list[str]] = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short slices (0.2 s) and N = 1, 16 only")
    parser.add_argument("--sizes", type=int, nargs="+", help="copies per step call (default 1 16 256)")
    parser.add_argument("--seconds", type=float, help="wall-clock length of one measured slice (default 1.0)")
    args = parser.parse_args(argv)
    sizes = args.sizes or ([1, 16] if args.quick else [1, 16, 256])
    seconds = args.seconds or (0.2 if args.quick else 1.0)
    torch.set_num_threads(1)  # as in training (threads=1)

    print(
        f"Frames/s, median of 3 slices of {seconds} s; {STEPS_PER_BATCH} steps per env per collected batch; "
        f"torch threads 1.\n"
    )
    print("| env | N | raw frames/s | ours (Collector) frames/s | overhead |")
    print("|---|---|---|---|---|")
    for name, n, raw, ours in rows(sizes, seconds):
        overhead = "-" if raw is None else f"{raw / ours:.1f}x"
        print(f"| {name} | {n} | {fmt(raw)} | {fmt(ours)} | {overhead} |", flush=True)


if __name__ == "__main__":
    main()
