"""Reading run folders: each run's config.yaml, metrics.csv and summary.json as a `Run`, and the
groups (env, algorithm) the report compares."""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
from omegaconf import OmegaConf

from unified.common.errors import UserError
from unified.common.safe_io import read_run_config

SKIP_DIRS = {".hydra", "checkpoints", ".git", ".venv", "__pycache__"}
SUMMARY_KEYS = ("max_reward", "steps_to_max", "time_to_max", "mean_step_ms", "frames", "seconds")


@dataclass
class Run:
    """One run folder as the report sees it."""

    path: Path
    env: str  # env label: env.name, plus env.id where the name does not say it (env=gym)
    algo: str
    seed: int
    window: Optional[int]  # metrics.window: the curve's y-axis unit
    config: dict
    summary: Optional[dict]  # None: the run never finished (killed, or still running)
    curve: np.ndarray  # (windows, 3): frames, seconds, reward, from metrics.csv
    problem: Optional[str] = None  # why the run is missing or partial; None for a complete run
    entity: str = ""  # its seed's name in the Rerun recording (seed_3, or seed_3_run2 for a repeat)
    success: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # goal envs: eval.csv's frames, success_rate

    @property
    def complete(self) -> bool:
        return self.problem is None

    @property
    def final_reward(self) -> float:
        return float(self.curve[-1, 2])


def env_label(env_cfg: dict) -> str:
    name = str(env_cfg.get("name"))
    env_id = env_cfg.get("id")
    return f"{name}:{env_id}" if env_id and str(env_id) not in name else name


def find_run_dirs(dirs: list[Path]) -> list[Path]:
    """Every folder holding a config.yaml under each DIR (a run folder, a sweep, a tree of sweeps)."""
    found: list[Path] = []
    for top in dirs:
        if not top.exists():
            raise UserError(f"no such folder: {top}; pass run or sweep folders (outputs/DATE/RUN, multirun/DATE/TIME)")
        if not top.is_dir():
            raise UserError(f"{top} is not a folder; pass the run folder that holds it, or a sweep folder above it")
        stack = [top]
        while stack:
            folder = stack.pop()
            if (folder / "config.yaml").is_file() and folder.name not in SKIP_DIRS:
                found.append(folder)
                continue  # run folders do not nest
            try:
                children = sorted((p for p in folder.iterdir() if p.is_dir() and p.name not in SKIP_DIRS), reverse=True)
            except OSError as err:
                raise UserError(f"cannot read folder {folder} ({err.strerror}); check its permissions") from None
            stack.extend(children)
    return list(dict.fromkeys(p.resolve() for p in found))


def _read_columns(path: Path, columns: tuple[str, ...], needs: str, only_with: Optional[str] = None) -> np.ndarray:
    """(rows, len(columns)) floats of a run's CSV file (none when it is missing), the rows where `only_with` has a
    value if given; a file that does not read so is one line naming what it `needs`."""
    if not path.is_file():
        return np.zeros((0, len(columns)))
    try:
        with open(path, newline="") as fh:
            rows = [
                tuple(float(r[c]) for c in columns) for r in csv.DictReader(fh) if only_with is None or r.get(only_with)
            ]
    except (KeyError, TypeError, ValueError, OSError, csv.Error) as err:
        raise UserError(
            f"unreadable {path} ({type(err).__name__}: {err}); {needs}: delete that run folder or pass the others"
        ) from None
    return np.array(rows, dtype=float).reshape(-1, len(columns))


def read_curve(path: Path) -> np.ndarray:
    """(windows, 3): frames, seconds, reward of each closed window in a run's metrics.csv (none when it is missing)."""
    return _read_columns(path, ("frames", "seconds", "reward"), "it needs the columns frames, seconds, reward")


def read_success_curve(path: Path) -> np.ndarray:
    """(evaluations, 2): frames and success rate of each eval.csv row that has one (goal envs); none otherwise."""
    return _read_columns(
        path, ("frames", "success_rate"), "its success_rate column needs numbers", only_with="success_rate"
    )


def _is_number(value) -> bool:
    """None (not measured) or an int or float of JSON or YAML; True/False are not numbers here."""
    return value is None or (isinstance(value, (int, float)) and not isinstance(value, bool))


def read_summary(folder: Path) -> Optional[dict]:
    """The run's summary.json, checked to hold the table's numbers; None when it has none (killed or still running)."""
    if not (folder / "summary.json").exists():
        return None
    try:
        summary = json.loads((folder / "summary.json").read_text())
        missing = [k for k in SUMMARY_KEYS if k not in summary]
    except (OSError, ValueError, UnicodeDecodeError, TypeError, RecursionError) as err:
        raise UserError(
            f"unreadable {folder / 'summary.json'} ({type(err).__name__}); delete it to report that run as "
            "partial, or rerun it"
        ) from None
    if not isinstance(summary, dict):
        missing = list(SUMMARY_KEYS)
    if missing:
        raise UserError(
            f"{folder / 'summary.json'} lacks {', '.join(missing)}; delete it to report that run as "
            "partial, or rerun it"
        )
    garbled = [k for k in SUMMARY_KEYS if not _is_number(summary[k])]
    if garbled or not isinstance(summary.get("eval") or {}, dict):
        raise UserError(
            f"{folder / 'summary.json'} has non-numbers at {', '.join(garbled) or 'eval'}; delete it to report "
            "that run as partial, or rerun it"
        )
    return summary


def load_run(folder: Path) -> Optional[Run]:
    """The run in `folder`, or None for a config.yaml that is not a run's (no env/algo, no run files)."""
    run_files = any((folder / name).exists() for name in ("metrics.csv", "summary.json"))
    try:  # plain YAML only (no tag runs code), interpolations resolved
        config = OmegaConf.to_container(
            read_run_config(folder / "config.yaml", fix="restore it from the run's sweep or remove that run folder")
        )
    except UserError:
        if not run_files:
            return None  # e.g. a Hydra config tree's own config.yaml, with ${...} of Hydra's
        raise
    env = config.get("env") if isinstance(config, dict) else None
    algo = config.get("algo") if isinstance(config, dict) else None
    if not (isinstance(env, dict) and env.get("name") and isinstance(algo, dict) and algo.get("name")):
        if not run_files:
            return None  # e.g. a Hydra config tree's own config.yaml
        raise UserError(
            f"{folder / 'config.yaml'} has no env.name or algo.name, so it is not a unified-run config; "
            "remove that folder from the report's input"
        )
    metrics_cfg = config.get("metrics") if isinstance(config.get("metrics"), dict) else {}
    window = metrics_cfg.get("window")
    summary = read_summary(folder)
    curve = read_curve(folder / "metrics.csv")
    seed = config.get("seed", summary.get("seed") if summary else None)
    if not all(v is None or (_is_number(v) and float(v).is_integer()) for v in (seed, window)):
        raise UserError(
            f"{folder / 'config.yaml'} has a seed or metrics.window that is not a whole number; restore it from the "
            "run's sweep or remove that run folder"
        )
    run = Run(
        path=folder,
        env=env_label(env),
        algo=str(algo["name"]),
        seed=int(seed) if seed is not None else -1,
        window=int(window) if window is not None else None,
        config=config,
        summary=summary,
        curve=curve,
        success=read_success_curve(folder / "eval.csv"),
    )
    if summary is None and len(curve):
        run.problem = (
            f"no summary.json (killed or still running); its {len(curve)} windows are drawn dashed, not counted"
        )
    elif summary is None:
        run.problem = "no summary.json and no rows in metrics.csv: it never closed a window"
    elif not len(curve) or summary["max_reward"] is None:
        run.problem = "finished without closing a window (metrics.csv has no rows): its budget was under one window"
    return run


def load_runs(dirs: list[Path]) -> list[Run]:
    folders = find_run_dirs(dirs)
    runs = [run for run in map(load_run, folders) if run is not None]
    if not runs:
        raise UserError(
            f"no run folders (a folder with config.yaml) under {', '.join(map(str, dirs))}; "
            "pass the outputs/ or multirun/ folder that unified-run wrote"
        )
    runs.sort(key=lambda r: (r.env, r.algo, r.seed, str(r.path)))
    seen: dict[tuple, int] = {}
    for run in runs:  # a seed run twice (two sweeps) keeps both, under distinct names
        key = (run.env, run.algo, run.seed)
        seen[key] = seen.get(key, 0) + 1
        run.entity = f"seed_{run.seed}" if seen[key] == 1 else f"seed_{run.seed}_run{seen[key]}"
    return runs


def group_runs(runs: list[Run]) -> dict[tuple[str, str], list[Run]]:
    groups: dict[tuple[str, str], list[Run]] = {}
    for run in runs:
        groups.setdefault((run.env, run.algo), []).append(run)
    return groups


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in d.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = json.dumps(value)
    return out


# Keys that may differ between the seeds of one group without making them different experiments.
_IGNORED_KEYS = ("seed", "resume", "progress", "device", "threads", "mode", "checkpoint.", "logger.")


def pooled_differences(runs: list[Run]) -> dict[str, list[str]]:
    """Config keys (other than the seed and plumbing) whose values differ between runs of one group."""
    flat = [_flatten(r.config) for r in runs]
    keys = sorted(set().union(*flat))
    diffs = {}
    for key in keys:
        if key in _IGNORED_KEYS or key.startswith(tuple(p for p in _IGNORED_KEYS if p.endswith("."))):
            continue
        values = list(dict.fromkeys(f.get(key, "(unset)") for f in flat))
        if len(values) > 1:
            diffs[key] = values
    return diffs
