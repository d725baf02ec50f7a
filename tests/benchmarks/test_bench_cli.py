"""scripts/bench_cli.py runs and prints its table (timings are never asserted: the machine's load decides them)."""

from __future__ import annotations

import subprocess
import sys

from conftest import ROOT


def test_bench_cli_prints_every_row_with_its_ratio():
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "bench_cli.py"), "--repeats", "1", "--markdown"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    rows = [line for line in result.stdout.splitlines() if line.startswith("| `")]
    assert len(rows) == 9 and sum("baseline" in r for r in rows) == 2
    assert all(("met" in r or "missed" in r) for r in rows if "baseline" not in r)
