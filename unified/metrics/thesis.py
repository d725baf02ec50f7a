"""The thesis's published numbers, as shipped beside this module: its result rows (Tables 5-11,
thesis_results.csv) and its dataset rows (Tables 4, 7, 9, thesis_datasets.csv)."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Optional

RESULTS_CSV = Path(__file__).parent / "thesis_results.csv"
DATASETS_CSV = Path(__file__).parent / "thesis_datasets.csv"


def result_rows(table: Optional[str] = None, path: Path = RESULTS_CSV) -> list[dict]:
    """The result rows in the thesis's order (columns: table, env, algorithm, max_reward,
    steps_to_max_thousand, time_to_max_s, mean_step_ms, budget_s); only `table`'s when given."""
    with open(path) as fh:
        return [row for row in csv.DictReader(fh) if table is None or row["table"] == table]


def thesis_results() -> dict[tuple[str, str], dict]:
    """The result rows by (env, algorithm)."""
    return {(row["env"], row["algorithm"]): row for row in result_rows()}


def thesis_datasets() -> dict[str, dict]:
    """The dataset rows by env name."""
    with open(DATASETS_CSV) as fh:
        return {row["env"]: row for row in csv.DictReader(fh)}


def format_table(summaries: list[dict]) -> str:
    """The thesis's table (Tables 5-11): max reward, steps and time to it, mean step duration;
    the thesis's own row below ours wherever it reports the same env and algorithm."""

    def fmt(v, spec):
        return "-" if v is None else format(v, spec)

    lines = [
        "| env | algorithm | max reward | steps to max (k) | time to max (s) | mean step (ms) "
        "| eval max | frames | seconds |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    thesis = thesis_results()
    for s in summaries:
        steps = None if s["steps_to_max"] is None else s["steps_to_max"] / 1000
        lines.append(
            f"| {s['env']} | {s['algo']} | {fmt(s['max_reward'], '.1f')} | {fmt(steps, '.1f')} "
            f"| {fmt(s['time_to_max'], '.2f')} | {fmt(s['mean_step_ms'], '.3f')} "
            f"| {fmt(s['eval']['max_reward'], '.1f')} | {s['frames']} | {s['seconds']:.1f} |"
        )
    for env, algo in dict.fromkeys((s["env"], s["algo"]) for s in summaries):
        row = thesis.get((env, algo))
        if row:
            lines.append(
                f"| {env} | {algo} (thesis, Table {row['table']}) | {row['max_reward']} "
                f"| {row['steps_to_max_thousand']} "
                f"| {row['time_to_max_s']} | {row['mean_step_ms']} | - | - | {row['budget_s']} |"
            )
    return "\n".join(lines)
