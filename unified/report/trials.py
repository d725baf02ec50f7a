"""A sweep's trials as the report sees them: SWEEP/sweep.csv (unified.sweeps writes it), read as plain CSV.
A trial that failed on a mistake has no run folder at all, so only its row says it ran."""

from __future__ import annotations

import csv
from pathlib import Path

from unified.report.runs import SKIP_DIRS

SWEEP_CSV = "sweep.csv"  # as unified.sweeps.SWEEP_CSV (not imported: the report never imports the CLI's side)
NOT_DONE = {
    "failed": "failed",
    "crashed": "crashed",
    "interrupted": "interrupted",
    "running": "running or killed (continue it: the same command with hydra.sweep.dir=SWEEP)",
}


def find_sweeps(dirs: list[Path]) -> list[Path]:
    """Every folder holding a sweep.csv under each DIR (a sweep folder, or a folder above sweeps)."""
    found, stack = [], [Path(d) for d in dirs if Path(d).is_dir()]
    while stack:
        folder = stack.pop()
        if (folder / SWEEP_CSV).is_file():
            found.append(folder)
        if (folder / "config.yaml").is_file():
            continue  # a run folder: no sweep inside
        try:
            stack.extend(sorted((p for p in folder.iterdir() if p.is_dir() and p.name not in SKIP_DIRS), reverse=True))
        except OSError:
            continue
    return list(dict.fromkeys(p.resolve() for p in found))


def failed_trials(dirs: list[Path]) -> list[str]:
    """One line per trial of the sweeps under `dirs` that did not finish: its sweep, number, overrides, status and
    error line. An unreadable sweep.csv is one line too, not an error: the runs are still reported."""
    lines = []
    for sweep in find_sweeps(dirs):
        try:
            with open(sweep / SWEEP_CSV, newline="", encoding="utf-8") as fh:
                rows = list(csv.DictReader(fh))
        except (OSError, UnicodeDecodeError, csv.Error) as err:
            lines.append(f"{sweep / SWEEP_CSV}: unreadable ({type(err).__name__})")
            continue
        for row in rows:
            if not isinstance(row, dict):
                continue
            status = str(row.get("status") or "")
            if status == "done":
                continue
            error = str(row.get("error") or "").strip()
            what = NOT_DONE.get(status, status or "no status")
            lines.append(
                f"{sweep}: trial #{row.get('job', '?')} ({row.get('overrides', '')}): {what}"
                + (f": {error}" if error else "")
            )
    return lines
