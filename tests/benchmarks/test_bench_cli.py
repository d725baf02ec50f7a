"""scripts/bench_cli.py prints its table: each row, its ratio to its own baseline and whether it met its target
(timings are never asserted: the machine's load decides them). The clock is replaced by fixed times per command,
so the table's arithmetic is checked; the commands themselves are the CLI tests' (tests/cli, tests/config)."""

from __future__ import annotations

import os

from conftest import load_script


def test_bench_cli_prints_every_row_with_its_ratio(monkeypatch, capsys):
    bench = load_script("bench_cli")
    timed = []

    def fixed_time(argv, cwd):
        assert os.path.isfile(argv[0]), argv[0]  # the installed unified-run, or this interpreter
        timed.append(argv)
        if argv[1:] == ["--help"]:
            return 2.0  # 2.0 / import torchrl's 4.0: 0.5x, over --help's 0.3x target
        return 4.0 if argv[1:] == ["-c", "import torchrl"] else 1.0

    monkeypatch.setattr(bench, "timed", fixed_time)
    monkeypatch.setattr("sys.argv", ["bench_cli.py", "--repeats", "3", "--markdown"])
    bench.main()
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| `")]
    assert len(rows) == 9 and sum("baseline" in r for r in rows) == 2
    assert len(timed) == 1 + 3 * 9  # the untimed --help (the schemas' cache), then 3 interleaved rounds
    help_row = next(r for r in rows if r.startswith("| `unified-run --help`"))
    assert "0.50x" in help_row and "missed" in help_row
    assert all("0.25x" in r and "met" in r for r in rows if "algo=ppoo" in r or "train.frames=-1" in r)
    assert all("1.00x `torch`" in r and "met" in r for r in rows if "train.frames=512" in r)
