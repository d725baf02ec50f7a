"""How fast `unified-run` answers when it runs nothing: `--help`, `--cfg job` and config mistakes, against
`python -c "import torchrl"` timed in the same run (what any command paid before composition stopped
importing torch).

Each command is a fresh process (the installed `unified-run` beside this interpreter), timed wall-clock;
the commands are interleaved, --repeats rounds, and each row is the median of its rounds and its ratio to
the median of `import torchrl`. One untimed `--help` first writes the schemas' cache (unified.schema_cache)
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
BASELINE = ("python -c 'import torchrl'", [sys.executable, "-c", "import torchrl"])
COMMANDS = [
    ("unified-run --help", [UNIFIED_RUN, "--help"]),
    ("unified-run algo=ppoo", [UNIFIED_RUN, "algo=ppoo"]),
    ("unified-run train.frames=-1", [UNIFIED_RUN, "train.frames=-1"]),
    ("unified-run algo.lr=abc", [UNIFIED_RUN, "algo.lr=abc"]),
    ("unified-run algo=dqn --cfg job", [UNIFIED_RUN, "algo=dqn", "--cfg", "job"]),
]
TARGET = 0.3  # issue 15: each answer below 0.3x of `import torchrl`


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
    with tempfile.TemporaryDirectory() as folder:  # a config mistake writes nothing; a folder of its own all the same
        cwd = Path(folder)
        timed([UNIFIED_RUN, "--help"], cwd)  # writes the schemas' cache for this source version
        times: dict[str, list[float]] = {name: [] for name, _ in [BASELINE, *COMMANDS]}
        for _ in range(args.repeats):
            for name, argv in [BASELINE, *COMMANDS]:
                times[name].append(timed(argv, cwd))
    base = statistics.median(times[BASELINE[0]])
    rows = [(name, statistics.median(times[name])) for name, _ in [BASELINE, *COMMANDS]]
    if args.markdown:
        print(f"| command | median s ({args.repeats} rounds) | vs `import torchrl` | target |")
        print("|---|---|---|---|")
        for name, median in rows:
            target = "baseline" if name == BASELINE[0] else ("met" if median / base < TARGET else "missed") + f" (< {TARGET}x)"
            print(f"| `{name}` | {median:.2f} | {median / base:.2f}x | {target} |")
    else:
        for name, median in rows:
            print(f"{name:36s} {median:6.2f} s  {median / base:5.2f}x")


if __name__ == "__main__":
    main()
