"""`unified-report`'s command line: user mistakes are one line on stderr and exit status 2."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional

from unified.common.errors import UserError
from unified.report.render import build_report


def main(argv: Optional[list[str]] = None) -> None:
    parser = argparse.ArgumentParser(
        prog="unified-report",
        description="The thesis's learning curves and results table, and rliable aggregates, from unified-run folders.",
    )
    parser.add_argument("dirs", nargs="+", metavar="DIR", help="run folders, sweep folders, or folders above them")
    parser.add_argument("--out", default="report", help="report folder, new or empty (default: ./report)")
    parser.add_argument("--rerun", action="store_true", help="also write report.rrd, the curves as a Rerun recording")
    parser.add_argument(
        "--score",
        choices=("max", "final"),
        default="max",
        help="per-run score for the aggregates: the max window reward (default) or the last window's",
    )
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap replications (default 2000)")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    args = parser.parse_args(argv)
    try:
        report = build_report(
            args.dirs, Path(args.out), rerun=args.rerun, score=args.score, reps=args.reps, seed=args.seed
        )
    except UserError as err:
        print(f"unified-report: error: {err}", file=sys.stderr)
        sys.exit(2)
    for line in report.problems:
        print(f"unified-report: missing or partial run: {line}", file=sys.stderr)
    for line in report.notes:
        print(f"unified-report: note: {line}", file=sys.stderr)
    for line in report.failed_trials:
        print(f"unified-report: failed trial: {line}", file=sys.stderr)
    print(f"report: {report.files['report.html']} ({len(report.runs)} runs)")


if __name__ == "__main__":
    main()
