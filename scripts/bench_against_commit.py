"""unified at another commit against this tree, on the same runs: do they learn the same, and how long do they take?

For each run (a preset and overrides), both trees train it in fresh processes, interleaved (the order reverses every
other round), with this venv's packages: the other commit from a `git worktree` of it (made under --worktree, left
there for the next call), put first on PYTHONPATH. Per run it prints whether metrics.csv's reward columns are
identical in both (same seed, same frames), and the median over the rounds of the per-round ratio of training
seconds (summary.json's "seconds": the training clock, collection and updates) and of the whole process's wall time,
this tree / the other (below 1: this tree is faster).

    .venv/bin/python scripts/bench_against_commit.py --base 7562826                     # the default runs, 3 rounds
    .venv/bin/python scripts/bench_against_commit.py --base 7562826 --extra fast=false  # the stock path, both trees
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))

from timing import ratio  # noqa: E402

RUNS = {
    "ppo_cartpole_seed": ["experiment=cartpole_seed_ppo", "train.frames=20000"],
    "dqn_cartpole": ["experiment=cartpole_dqn", "train.frames=8000"],
    "sac_pendulum": ["experiment=pendulum_sac", "train.frames=3000"],
    "td3_pendulum": ["experiment=pendulum_td3", "train.frames=3000"],
    "ppo_halfcheetah": ["env=halfcheetah", "algo=ppo", "algo.steps_per_batch=256", "train.frames=4096"],
}
COMMON = ["progress=none", "eval.every=0", "checkpoint.every_seconds=null", "threads=1", "seed=3"]


def worktree(base: str, folder: Path) -> Path:
    """A checkout of `base` (made once, reused while it is at that commit)."""
    rev = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", base], check=True, capture_output=True, text=True
    ).stdout.strip()
    path = folder / rev[:12]
    if not path.exists():
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), rev], check=True, capture_output=True
        )
    return path


def train(tree: Path, overrides: list[str], run_dir: Path) -> tuple[float, float, list]:
    """(training seconds, wall seconds, reward rows of metrics.csv) of one run of `tree`'s unified."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    code = "import sys; from unified.cli import main; sys.argv = ['unified-run', *sys.argv[1:]]; main()"
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-c", code, *overrides, f"hydra.run.dir={run_dir}"],
        env=env,
        cwd=tree,
        check=True,
        stdout=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - start
    seconds = json.loads((run_dir / "summary.json").read_text())["seconds"]
    with open(run_dir / "metrics.csv", newline="") as fh:
        rows = [[v for k, v in row.items() if "reward" in k or "return" in k] for row in csv.DictReader(fh)]
    return seconds, wall, rows


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="the commit to compare against (e.g. the last landed one)")
    parser.add_argument("--runs", nargs="+", default=list(RUNS), choices=list(RUNS))
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--extra", nargs="*", default=[], help="more overrides for both trees, e.g. fast=false")
    parser.add_argument("--worktree", type=Path, default=Path(tempfile.gettempdir()) / "unified-bench-worktrees")
    args = parser.parse_args(argv)
    trees = {"this": ROOT, "base": worktree(args.base, args.worktree)}
    print(
        f"| run ({' '.join(args.extra) or 'defaults'}) | same rewards | training s, this / base | wall s, this / base |"
    )
    print("|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.runs:
            overrides = [*RUNS[name], *COMMON, *args.extra]
            results = {side: [] for side in trees}
            for r in range(args.rounds):
                for side in ("this", "base") if r % 2 == 0 else ("base", "this"):
                    results[side].append(train(trees[side], overrides, Path(tmp) / f"{name}_{side}_{r}"))
            same = all(a[2] == b[2] for a, b in zip(results["this"], results["base"]))
            seconds = ratio(
                [r[0] for r in results["this"]], [r[0] for r in results["base"]]
            )  # a time ratio: this / base
            wall = ratio([r[1] for r in results["this"]], [r[1] for r in results["base"]])
            medians = {side: statistics.median(r[0] for r in results[side]) for side in trees}
            print(
                f"| {name} | {'yes' if same else 'NO'} | {seconds:.2f}x "
                f"({medians['this']:.1f} / {medians['base']:.1f}) | "
                f"{wall:.2f}x |",
                flush=True,
            )


if __name__ == "__main__":
    main()
