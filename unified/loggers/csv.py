"""CSV files in the run folder (always on):
metrics.csv (training-stream windows), eval.csv (evaluation windows), updates.csv (per batch)."""

from __future__ import annotations

import csv
from pathlib import Path

from unified.loggers.base import Logger
from unified.metrics import Window

COLUMNS = {"train": ["window", "frames", "seconds", "reward"], "eval": ["window", "frames", "seconds", "reward", "episode_return"]}
FILES = {"train": "metrics.csv", "eval": "eval.csv"}


class _CSVFile:
    """One CSV file, flushed per row, whose rows can be counted and cut. Its header is fixed
    (`columns`) or grows with the keys it is given (updates.csv: an off-policy algorithm logs its
    losses only once learning starts): a new key rewrites the file once with the wider header."""

    def __init__(self, path: Path, columns: list[str] | None = None):
        self.path, self.columns, self.rows = path, columns, 0
        self.growing = columns is None
        self._fh = None
        self._writer = None

    def _open(self):
        new = not self.path.exists() or self.path.stat().st_size == 0
        self._fh = open(self.path, "a", newline="")
        self._writer = csv.DictWriter(self._fh, fieldnames=self.columns, extrasaction="ignore")
        if new:
            self._writer.writeheader()

    def ensure_header(self) -> None:
        if self._writer is None:
            self._open()

    def write(self, row: dict) -> None:
        if self._writer is None:
            if self.columns is None:
                self.columns = list(row)
            self._open()
        if self.growing and not set(row) <= set(self.columns):
            self._widen([key for key in row if key not in self.columns])
        self._writer.writerow(row)
        self._fh.flush()
        self.rows += 1

    def _widen(self, new_columns: list[str]) -> None:
        self.close()
        with open(self.path, newline="") as fh:
            old = list(csv.DictReader(fh))
        self.columns = [*self.columns, *new_columns]
        tmp = self.path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=self.columns)
            writer.writeheader()
            writer.writerows(old)
        tmp.replace(self.path)
        self._open()

    def truncate(self, rows: int) -> None:
        if not self.path.exists():
            return
        lines = self.path.read_text().splitlines(keepends=True)
        if lines:
            self.columns = next(csv.reader([lines[0]]))
        self.path.write_text("".join(lines[: rows + 1]))
        self.rows = max(0, min(rows, len(lines) - 1))

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh, self._writer = None, None


class CSVLogger(Logger):
    def __init__(self, run_dir: Path):
        run_dir = Path(run_dir)
        self.files = {stream: _CSVFile(run_dir / name, COLUMNS[stream]) for stream, name in FILES.items()}
        for f in self.files.values():
            f.ensure_header()  # a run too short for one window still has its (empty) table
        self.files["updates"] = _CSVFile(run_dir / "updates.csv")

    def log_window(self, stream: str, window: Window) -> None:
        self.files[stream].write({"window": window.index, "frames": window.frames, "seconds": f"{window.seconds:.4f}",
                                  "reward": window.reward, "episode_return": window.episode_return})

    def log_scalars(self, frames: int, seconds: float, scalars: dict[str, float]) -> None:
        self.files["updates"].write({"frames": frames, "seconds": f"{seconds:.4f}", **scalars})

    def position(self) -> dict:
        return {name: f.rows for name, f in self.files.items()}

    def rewind(self, position: dict) -> None:
        for name, f in self.files.items():
            f.truncate(position.get(name, 0))

    def close(self) -> None:
        for f in self.files.values():
            f.close()
