"""CSV files in the run folder (always on):
metrics.csv (training-stream windows), eval.csv (evaluation windows), updates.csv (per batch)."""

from __future__ import annotations

import csv
import os
from pathlib import Path

from unified.common.errors import UserError, one_line
from unified.config.validation import disk_full_error, is_disk_full
from unified.loggers.base import LOGGERS, Logger
from unified.metrics import Window

COLUMNS = {
    "train": ["window", "frames", "seconds", "reward"],
    "eval": ["window", "frames", "seconds", "reward", "episode_return"],
}
FILES = {"train": "metrics.csv", "eval": "eval.csv"}
# eval.episodes adds these to eval.csv (docs/metrics.md); the eval.steps window keeps the columns above
EVAL_EPISODE_COLUMNS = ["episodes", "return_mean", "return_std", "length_mean", "length_std", "success_rate"]
SUCCESS_COLUMN = "success_rate"  # a goal env's eval.steps windows add it (the share of ended episodes that succeeded)
LINE_END = "\n"  # csv's default is "\r\n"; every CSV unified writes ends its rows with "\n" alone


def _dict_writer(fh, columns: list[str]) -> csv.DictWriter:
    return csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore", lineterminator=LINE_END)


class _CSVFile:
    """One CSV file, flushed per row, whose rows can be counted and cut. Its header is fixed
    (`columns`) or grows with the keys it is given (updates.csv: an off-policy algorithm logs its
    losses only once learning starts): a new key rewrites the file once with the wider header.

    A full disk never leaves the file half-written: the header and every rewrite go through a
    temporary file and a rename, and a row that does not fit is cut off again, so the file keeps its
    header and whole rows only; the write then raises DiskFullError (one line, naming the file)."""

    def __init__(self, path: Path, columns: list[str] | None = None):
        self.path, self.columns, self.rows = path, columns, 0
        self.growing = columns is None
        self._fh = None
        self._writer = None

    def _open(self):
        if not self.path.exists() or self.path.stat().st_size == 0:
            self._replace_with(lambda fh: _dict_writer(fh, self.columns).writeheader())
        self._fh = open(self.path, "a", newline="")
        self._writer = _dict_writer(self._fh, self.columns)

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
        size = os.fstat(self._fh.fileno()).st_size  # whole rows only: every row is flushed
        try:
            self._writer.writerow(row)
            self._fh.flush()
        except OSError as err:
            self._cut(size)
            raise self._error(err) from None
        self.rows += 1

    def _cut(self, size: int) -> None:
        """After a failed write: drops the buffered rest of the row and whatever part reached the file."""
        fh, self._fh, self._writer = self._fh, None, None
        try:
            fh.close()  # may flush more of the row, or fail again: cut below either way
        except OSError:
            pass
        try:
            os.truncate(self.path, size)
        except OSError:
            pass

    def _error(self, err: OSError) -> Exception:
        return disk_full_error(self.path.parent, str(self.path)) if is_disk_full(err) else err

    def _replace_with(self, write) -> None:
        """Writes the whole file anew through `write(fh)` into a temporary file, then renames it over
        the old one: a failure leaves the old file as it was."""
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        try:
            with open(tmp, "w", newline="") as fh:
                write(fh)
        except OSError as err:
            tmp.unlink(missing_ok=True)
            raise self._error(err) from None
        tmp.replace(self.path)

    def _widen(self, new_columns: list[str]) -> None:
        self.close()
        with open(self.path, newline="") as fh:
            old = list(csv.DictReader(fh))
        columns = [*self.columns, *new_columns]

        def write(fh):
            writer = _dict_writer(fh, columns)
            writer.writeheader()
            writer.writerows(old)

        self._replace_with(write)
        self.columns = columns
        self._open()

    def truncate(self, rows: int) -> None:
        self.close()  # the file is replaced below: the next row opens the new one
        if not self.path.exists():
            return
        with open(self.path, newline="") as fh:  # records, not lines: a quoted field may hold a line break
            records = list(csv.reader(fh))
        if records:
            self.columns = records[0]
        kept = records[: rows + 1]
        self._replace_with(lambda fh: csv.writer(fh, lineterminator=LINE_END).writerows(kept))  # one line ending
        self.rows = max(0, len(kept) - 1)

    def check_kept_rows(self, rows: int) -> None:
        """Before a resume cuts the file back to the checkpoint's `rows`: a file that is not UTF-8 text, whose
        header is not this file's, that holds fewer rows, or whose kept rows are not numbers is a UserError
        naming it (nothing is cut or written: the run's record stays as the user left it)."""
        if not self.path.exists():
            return

        def damaged(problem: str) -> UserError:
            return UserError(
                f"resume=true: {self.path} {problem}; restore it, or start a new run in another hydra.run.dir"
            )

        try:
            text = self.path.read_bytes().decode("utf-8")
        except OSError as err:
            raise damaged(f"is unreadable ({err.strerror or type(err).__name__})") from None
        except UnicodeDecodeError as err:
            raise damaged(f"holds bytes that are not UTF-8 text (at byte {err.start}): it is damaged") from None
        lines = text.splitlines()  # what `truncate` counts rows by
        if not lines:
            if rows:
                raise damaged(f"is empty, the checkpoint counted {rows} rows in it")
            return
        try:
            parsed = list(csv.reader(lines[: rows + 1]))
        except csv.Error as err:
            raise damaged(f"is not a CSV table ({one_line(err, 80)}): it is damaged") from None
        header = parsed[0] if parsed else []
        fixed = self.columns if not self.growing else None
        if (fixed is not None and header != fixed) or (
            fixed is None
            and (header[:2] != ["frames", "seconds"] or len(set(header)) != len(header) or not all(header))
        ):
            want = ",".join(fixed) if fixed is not None else "frames,seconds,..."
            raise damaged(f"does not start with its header ({want}): it is damaged")
        if len(lines) - 1 < rows:
            raise damaged(f"holds {len(lines) - 1} rows, the checkpoint counted {rows}: rows were lost")
        for number, row in enumerate(parsed[1:], 2):
            if len(row) != len(header) or not all(cell == "" or _is_number(cell) for cell in row):
                raise damaged(f"line {number} is not a row of {len(header)} numbers: it is damaged")

    def close(self) -> None:
        if self._fh is not None:
            fh, self._fh, self._writer = self._fh, None, None
            try:
                fh.close()
            except OSError as err:
                raise self._error(err) from None


def _header(path: Path) -> list[str]:
    """The first record of the CSV file at `path` ([] when it is missing, unreadable or not a table: the resume's
    own check then names what is wrong)."""
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            return next(csv.reader(fh), [])
    except (OSError, UnicodeDecodeError, csv.Error):
        return []


def _is_number(cell: str) -> bool:
    """A cell a row of ours holds: a number (nan and inf included) or a flag."""
    if cell in ("True", "False"):
        return True
    try:
        float(cell)
    except ValueError:
        return False
    return True


@LOGGERS.register("csv", None)
class CSVLogger(Logger):
    @staticmethod
    def wanted(logger_cfg) -> bool:
        return True  # always: the run's own record, read by unified-report and resume

    def __init__(self, run_dir: Path):
        run_dir = Path(run_dir)
        self.files = {stream: _CSVFile(run_dir / name, COLUMNS[stream]) for stream, name in FILES.items()}
        header = _header(run_dir / FILES["eval"])
        if header in ([*COLUMNS["eval"], *EVAL_EPISODE_COLUMNS], [*COLUMNS["eval"], SUCCESS_COLUMN]):
            self.files["eval"].columns = header  # a run with eval.episodes, or a goal env's eval.steps windows
        for f in self.files.values():
            f.ensure_header()  # a run too short for one window still has its (empty) table
        self.files["updates"] = _CSVFile(run_dir / "updates.csv")

    def log_window(self, stream: str, window: Window) -> None:
        row = {
            "window": window.index,
            "frames": window.frames,
            "seconds": f"{window.seconds:.4f}",
            "reward": window.reward,
            "episode_return": window.episode_return,
        }
        file = self.files[stream]
        if window.episodes is not None:  # eval.episodes: its columns, added to the header at its first evaluation
            file.ensure_header()
            if EVAL_EPISODE_COLUMNS[0] not in file.columns:
                file._widen(EVAL_EPISODE_COLUMNS)
            row.update(
                episodes=window.episodes,
                return_mean=window.episode_return,
                return_std=window.return_std,
                length_mean=window.length_mean,
                length_std=window.length_std,
                success_rate=window.success_rate,  # None (an empty cell) where the env reports no is_success
            )
        elif window.success_rate is not None and stream == "eval":  # eval.steps on a goal env: its success rate
            file.ensure_header()
            if SUCCESS_COLUMN not in file.columns:
                file._widen([SUCCESS_COLUMN])
            row[SUCCESS_COLUMN] = window.success_rate
        file.write(row)

    def log_scalars(self, frames: int, seconds: float, scalars: dict[str, float]) -> None:
        self.files["updates"].write({"frames": frames, "seconds": f"{seconds:.4f}", **scalars})

    def position(self) -> dict:
        return {name: f.rows for name, f in self.files.items()}

    def rewind(self, position: dict) -> None:
        for name, f in self.files.items():  # all three checked before any is cut: a refusal changes nothing
            f.check_kept_rows(position.get(name, 0))
        for name, f in self.files.items():
            f.truncate(position.get(name, 0))

    def close(self) -> None:
        for f in self.files.values():
            f.close()
