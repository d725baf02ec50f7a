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
