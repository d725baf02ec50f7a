"""How fast `unified-run` starts: `--help`, `--cfg job` and config mistakes (which run nothing) against
`python -c "import torchrl"` (what any command paid before composition stopped importing torch), and a
whole 512-frame CartPole run against `python -c "import torch"` (with fast=false too: tensordict's own
from_any, which imports pandas, instead of unified.fast.shortcuts), each baseline timed in the same run.

Each command is a fresh process (the installed `unified-run` beside this interpreter), timed wall-clock;
the commands are interleaved, --repeats rounds, and each row is the median of its rounds and its ratio to
the median of `import torchrl`. One untimed `--help` first writes the schemas' cache (unified.config.schema_cache)
for this source version, as the first command after an install or an edit does.

    .venv/bin/python scripts/bench_cli.py               # 7 rounds, about a minute on 2 cores
    .venv/bin/python scripts/bench_cli.py --markdown    # the table for docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

UNIFIED_RUN = str(Path(sys.executable).parent / "unified-run")
TORCHRL, TORCH = "python -c 'import torchrl'", "python -c 'import torch'"
BASELINES = {TORCHRL: [sys.executable, "-c", "import torchrl"], TORCH: [sys.executable, "-c", "import torch"]}
RUN_512 = ["env=cartpole", "train.frames=512", "eval.every=0", "progress=none"]
# (row, command, baseline, target ratio): the answers below 0.3x of `import torchrl`,
# a short run below 3x `import torch`
COMMANDS = [
    ("unified-run --help", [UNIFIED_RUN, "--help"], TORCHRL, 0.3),
    ("unified-run algo=ppoo", [UNIFIED_RUN, "algo=ppoo"], TORCHRL, 0.3),
    ("unified-run train.frames=-1", [UNIFIED_RUN, "train.frames=-1"], TORCHRL, 0.3),
    ("unified-run algo.lr=abc", [UNIFIED_RUN, "algo.lr=abc"], TORCHRL, 0.3),
    ("unified-run algo=dqn --cfg job", [UNIFIED_RUN, "algo=dqn", "--cfg", "job"], TORCHRL, 0.3),
    ("unified-run " + " ".join(RUN_512), [UNIFIED_RUN, *RUN_512], TORCH, 3.0),
    # tensordict's own paths (no unified.fast.shortcuts), and TorchRL's modules
    ("unified-run " + " ".join(RUN_512) + " fast=false", [UNIFIED_RUN, *RUN_512, "fast=false"], TORCH, 3.0),
]


def timed(argv: list[str], cwd: Path) -> float:
    start = time.perf_counter()
    subprocess.run(argv, cwd=cwd, capture_output=True, check=False)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="interleaved rounds; each row is the median")
    parser.add_argument("--markdown", action="store_true", help="print the table as markdown")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error("--repeats must be at least 1")
    with tempfile.TemporaryDirectory() as folder:  # the run's folders go there
        cwd = Path(folder)
        timed([UNIFIED_RUN, "--help"], cwd)  # writes the schemas' cache for this source version
        times: dict[str, list[float]] = {name: [] for name in [*BASELINES, *(row for row, *_ in COMMANDS)]}
        for _ in range(args.repeats):
            for name, argv in [*BASELINES.items(), *((row, argv) for row, argv, *_ in COMMANDS)]:
                times[name].append(timed(argv, cwd))
    medians = {name: statistics.median(values) for name, values in times.items()}
    if args.markdown:
        print(f"| command | median s ({args.repeats} rounds) | ratio | target |")
        print("|---|---|---|---|")
        for name in BASELINES:
            print(f"| `{name}` | {medians[name]:.2f} | 1.00x | baseline |")
        for row, _, base, target in COMMANDS:
            ratio = medians[row] / medians[base]
            print(
                f"| `{row}` | {medians[row]:.2f} | {ratio:.2f}x `{base.split()[-1][:-1]}` "
                f"| {'met' if ratio < target else 'missed'} (< {target}x) |"
            )
    else:
        for name in BASELINES:
            print(f"{name:60s} {medians[name]:6.2f} s")
        for row, _, base, target in COMMANDS:
            print(
                f"{row:60s} {medians[row]:6.2f} s  {medians[row] / medians[base]:5.2f}x of {base.split()[-1][:-1]} "
                f"(target < {target}x)"
            )


if __name__ == "__main__":
    main()
