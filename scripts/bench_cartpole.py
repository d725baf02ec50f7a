"""Thesis Table 5 on this machine: PPO and DQN on the seed-protocol CartPole (env=cartpole_seed).

For each algorithm, 5 seeds (by default) of its preset (conf/experiment/cartpole_seed_<algo>.yaml),
each with a wall-clock training budget; per seed the thesis's metrics from the run's summary.json
(max window reward, steps and training time to its first maximum, mean step duration), then the
medians beside the thesis's numbers (unified/metrics/thesis_results.csv or --thesis-csv).
Then the collector's throughput: frames/s of our Collector (random policy) over the native
batched CartPole and over gymnasium's CartPole-v1 through our gym adapter, beside raw gymnasium
stepping (`make_vec` sync, random actions) with the same number of envs, in the same run.

    .venv/bin/python scripts/bench_cartpole.py                 # ~3-4 minutes on 2 cores
    .venv/bin/python scripts/bench_cartpole.py --seeds 2 --ppo-seconds 5 --dqn-seconds 10
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Optional

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import torch  # noqa: E402
from bench_envs import collector_rate, raw_gym_rate  # noqa: E402

from unified.config.schemas import compose_config  # noqa: E402
from unified.envs import ENVS  # noqa: E402
from unified.envs.gym import GymConfig  # noqa: E402
from unified.loop.launch import run_experiment  # noqa: E402
from unified.metrics.thesis import RESULTS_CSV, result_rows  # noqa: E402

CPU = torch.device("cpu")


def thesis_rows(path: Path, table: str) -> dict[str, dict]:
    return {row["algorithm"]: row for row in result_rows(table, path)} if path.is_file() else {}


def run_seeds(algo: str, seeds: int, seconds: float, extra: list[str]) -> list[dict]:
    summaries = []
    for seed in range(seeds):
        overrides = [
            f"experiment=cartpole_seed_{algo}",
            f"seed={seed}",
            f"train.seconds={seconds}",
            "train.frames=100000000",
            "eval.every=0",
            "checkpoint.every=100000000",
            "progress=none",
            *extra,
        ]
        with tempfile.TemporaryDirectory() as tmp:
            s = run_experiment(compose_config(overrides), Path(tmp) / "run")
        summaries.append(s)
        time_to_max = "-" if s["time_to_max"] is None else f"{s['time_to_max']:.2f} s"
        print(
            f"#   {algo} seed {seed}: max {s['max_reward']} at {s['steps_to_max']} frames, {time_to_max}; "
            f"{s['mean_step_ms']:.3f} ms/step",
            file=sys.stderr,
            flush=True,
        )
    return summaries


def median(values: list[Optional[float]]) -> Optional[float]:
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def fmt(value: Optional[float], spec: str) -> str:
    return "-" if value is None else format(value, spec)


def main(argv: Optional[list[str]] = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--ppo-seconds", type=float, default=15.0, help="training budget per PPO run (thesis: 150)")
    parser.add_argument("--dqn-seconds", type=float, default=25.0, help="training budget per DQN run (thesis: 150)")
    parser.add_argument(
        "--sizes", type=int, nargs="+", default=[1, 8, 64, 256], help="env counts for the throughput table"
    )
    parser.add_argument("--thesis-csv", type=Path, default=RESULTS_CSV)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)

    thesis = thesis_rows(args.thesis_csv, "5")
    print(f"## Seed-protocol CartPole (thesis Table 5): medians over {args.seeds} seeds\n")
    print(
        "| algorithm | max reward (seeds at 750) | steps to max (k) | time to max (s) | mean step (ms) "
        "| thesis: max / steps (k) / time (s) / step (ms) | time vs thesis |"
    )
    print("|---|---|---|---|---|---|---|")
    for algo, seconds in (("ppo", args.ppo_seconds), ("dqn", args.dqn_seconds)):
        runs = run_seeds(algo, args.seeds, seconds, [])
        perfect = sum(1 for s in runs if s["max_reward"] is not None and s["max_reward"] >= 750)
        max_reward = median([s["max_reward"] for s in runs])
        steps = median([s["steps_to_max"] / 1000 if s["steps_to_max"] is not None else None for s in runs])
        time_to_max = median([s["time_to_max"] for s in runs])
        step_ms = median([s["mean_step_ms"] for s in runs])
        t = thesis.get(algo)
        theirs = (
            "-"
            if t is None
            else f"{t['max_reward']} / {t['steps_to_max_thousand']} / {t['time_to_max_s']} / {t['mean_step_ms']}"
        )
        reached = (
            t is not None
            and time_to_max is not None
            and max_reward is not None
            and max_reward >= float(t["max_reward"])
        )
        ratio = f"{float(t['time_to_max_s']) / time_to_max:.0f}x faster" if reached else "-"
        print(
            f"| {algo} | {fmt(max_reward, '.1f')} ({perfect}/{len(runs)}) | {fmt(steps, '.0f')} "
            f"| {fmt(time_to_max, '.2f')} | {fmt(step_ms, '.3f')} | {theirs} | {ratio} |",
            flush=True,
        )

    print(
        "\n## Collector throughput: frames/s (median of 3 one-second slices), random policy, "
        "32 steps per env per batch\n"
    )
    print(
        "| N envs | raw gymnasium CartPole-v1 (make_vec sync) | ours: native cartpole | ours: env=gym CartPole-v1 "
        "| native vs raw | gym adapter vs raw |"
    )
    print("|---|---|---|---|---|---|")
    for n in args.sizes:
        raw = raw_gym_rate("CartPole-v1", n, 1.0)
        native_env = ENVS["cartpole"].target(ENVS["cartpole"].config(), n, CPU)
        native_env.set_seed(0)
        native = collector_rate(native_env, n, 1.0)
        gym_env = ENVS["gym"].target(GymConfig(id="CartPole-v1"), n, CPU)
        gym_env.set_seed(0)
        adapted = collector_rate(gym_env, n, 1.0)
        print(
            f"| {n} | {raw:,.0f} | {native:,.0f} | {adapted:,.0f} | {native / raw:.2f}x | {adapted / raw:.2f}x |",
            flush=True,
        )


if __name__ == "__main__":
    main()
