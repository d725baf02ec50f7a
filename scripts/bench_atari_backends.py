"""env=atari's two backends side by side: gymnasium's sync vector env (env.backend=gymnasium) against envpool
(env.backend=envpool, TorchRL's MultiThreadedEnvWrapper), frames/s at N copies, with a random policy and with
atari_ppo's CNN policy choosing every action.

Frames are agent steps (4 emulator frames each), the whole TorchRL env included (our wrappers, frame stack 4).
Each cell is the median over --repeats rounds, the backends interleaved in each round (scripts/timing.py), and the
ratio is the median of the rounds' envpool / gymnasium ratios, measured in the same run.

    .venv/bin/python scripts/bench_atari_backends.py --game Pong --envs 1 8 64 --repeats 3
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from timing import interleaved, ratio  # noqa: E402

BACKENDS = ("gymnasium", "envpool")


def build(game: str, backend: str, num_envs: int, folder: Path):
    """The training env and the atari_ppo policy an `experiment=atari_ppo` run would build."""
    from unified.config.schemas import compose_config
    from unified.loop.experiment import Experiment

    overrides = [
        "experiment=atari_ppo",
        f"env.game={game}",
        f"env.backend={backend}",
        f"env.num_envs={num_envs}",
        "env.eval_num_envs=1",
        "progress=none",
    ]
    experiment = Experiment(compose_config(overrides), folder / f"{backend}_{num_envs}")
    return experiment.env, experiment.algo.collect_policy


def frames_per_second(env, policy, steps: int) -> float:
    """Agent steps per second of `steps` step calls (after 5 untimed ones), policy None: uniform random actions."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    td = env.reset()
    with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
        for i in range(steps + 5):
            if i == 5:
                start = time.perf_counter()
            td = env.rand_action(td) if policy is None else policy(td)
            _, td = env.step_and_maybe_reset(td)
    return steps * env.batch_size.numel() / (time.perf_counter() - start)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--game", default="Pong")
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 8, 64])
    parser.add_argument("--frames", type=int, default=1500, help="frames per timed slice (at least 20 steps)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)  # as unified-run's threads=1 default
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.envs:
            built = {backend: build(args.game, backend, n, Path(tmp)) for backend in BACKENDS}
            steps = max(20, args.frames // n)
            for label in ("random", "atari_ppo CNN"):
                slices = interleaved(
                    lambda backend: frames_per_second(
                        built[backend][0], None if label == "random" else built[backend][1], steps
                    ),
                    list(BACKENDS),
                    args.repeats,
                )
                gym_fps, pool_fps = slices
                rows.append(
                    (n, label, statistics.median(gym_fps), statistics.median(pool_fps), ratio(pool_fps, gym_fps))
                )
                print(f"# N={n} {label}: {rows[-1][2]:.0f} / {rows[-1][3]:.0f} frames/s", flush=True)
            for env, _ in built.values():
                env.close()
    print(f"\n{args.game}, frames/s (agent steps, frame stack 4), median of {args.repeats} interleaved rounds")
    print("| N | policy | gymnasium frames/s | envpool frames/s | envpool / gymnasium |")
    print("|---|---|---|---|---|")
    for n, label, gym_fps, pool_fps, rate in rows:
        print(f"| {n} | {label} | {gym_fps:.0f} | {pool_fps:.0f} | {rate:.2f}x |")


if __name__ == "__main__":
    main()
