"""`unified-report DIR... [--out REPORT_DIR] [--rerun]`: the thesis's figures and tables (chapter 4,
Figures 14-22, Tables 5-11) and rliable's aggregates, built from finished run folders.

It reads what runs wrote (config.yaml, metrics.csv, summary.json) and never imports the CLI or
touches a run folder. docs/reports.md says what each output file holds and how its intervals and
normalisation are defined. Every interval is a 95% percentile stratified-bootstrap confidence
interval from rliable (`library.get_interval_estimates`, seeded with `--seed`).
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import csv
import html
import json
import math
import sys
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Optional

import numpy as np
from omegaconf import OmegaConf

from unified.errors import UserError
from unified.safe_io import read_run_config
from unified.metrics.thesis import thesis_results

CI = 0.95  # coverage of every interval in the report
GRID_POINTS = 200  # points of the common time / frames grid the seeds' curves are resampled onto
SKIP_DIRS = {".hydra", "checkpoints", ".git", ".venv", "__pycache__"}
SUMMARY_KEYS = ("max_reward", "steps_to_max", "time_to_max", "mean_step_ms", "frames", "seconds")
# The thesis's table (Tables 5-11): summary.json key, column title, unit scale, number format.
TABLE_COLUMNS = (("max_reward", "max reward", 1.0, ".1f"),
                 ("steps_to_max", "steps to max (k)", 1e-3, ".1f"),
                 ("time_to_max", "time to max (s)", 1.0, ".2f"),
                 ("mean_step_ms", "mean step (ms)", 1.0, ".3f"))
CSV_NAMES = {"max_reward": "max_reward", "steps_to_max": "steps_to_max_k", "time_to_max": "time_to_max_s", "mean_step_ms": "mean_step_ms"}
THESIS_KEYS = {"max_reward": "max_reward", "steps_to_max": "steps_to_max_thousand", "time_to_max": "time_to_max_s", "mean_step_ms": "mean_step_ms"}
AGGREGATES = ("median", "iqm", "mean")  # rliable's aggregate_median / aggregate_iqm / aggregate_mean, in this order


# ---------------------------------------------------------------------------------------------
# Reading run folders
# ---------------------------------------------------------------------------------------------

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


def _read_curve(path: Path) -> np.ndarray:
    if not path.is_file():
        return np.zeros((0, 3))
    try:
        with open(path, newline="") as fh:
            rows = [(float(r["frames"]), float(r["seconds"]), float(r["reward"])) for r in csv.DictReader(fh)]
    except (KeyError, TypeError, ValueError, OSError, csv.Error) as err:
        raise UserError(f"unreadable {path} ({type(err).__name__}: {err}); it needs the columns frames, seconds, reward: "
                        "delete that run folder or pass the others") from None
    return np.array(rows, dtype=float).reshape(-1, 3)


def _is_number(value) -> bool:
    """None (not measured) or an int or float of JSON or YAML; True/False are not numbers here."""
    return value is None or (isinstance(value, (int, float)) and not isinstance(value, bool))


def load_run(folder: Path) -> Optional[Run]:
    """The run in `folder`, or None for a config.yaml that is not a run's (no env/algo, no run files)."""
    run_files = any((folder / name).exists() for name in ("metrics.csv", "summary.json"))
    try:  # plain YAML only (no tag runs code), interpolations resolved
        config = OmegaConf.to_container(read_run_config(folder / "config.yaml", fix="restore it from the run's sweep or remove that run folder"))
    except UserError:
        if not run_files:
            return None  # e.g. a Hydra config tree's own config.yaml, with ${...} of Hydra's
        raise
    env = config.get("env") if isinstance(config, dict) else None
    algo = config.get("algo") if isinstance(config, dict) else None
    if not (isinstance(env, dict) and env.get("name") and isinstance(algo, dict) and algo.get("name")):
        if not run_files:
            return None  # e.g. a Hydra config tree's own config.yaml
        raise UserError(f"{folder / 'config.yaml'} has no env.name or algo.name, so it is not a unified-run config; "
                        "remove that folder from the report's input")
    metrics_cfg = config.get("metrics") if isinstance(config.get("metrics"), dict) else {}
    window = metrics_cfg.get("window")
    summary = None
    if (folder / "summary.json").exists():
        try:
            summary = json.loads((folder / "summary.json").read_text())
            missing = [k for k in SUMMARY_KEYS if k not in summary]
        except (OSError, ValueError, UnicodeDecodeError, TypeError, RecursionError) as err:
            raise UserError(f"unreadable {folder / 'summary.json'} ({type(err).__name__}); delete it to report that run as "
                            "partial, or rerun it") from None
        if not isinstance(summary, dict):
            missing = list(SUMMARY_KEYS)
        if missing:
            raise UserError(f"{folder / 'summary.json'} lacks {', '.join(missing)}; delete it to report that run as "
                            "partial, or rerun it")
        garbled = [k for k in SUMMARY_KEYS if not _is_number(summary[k])]
        if garbled or not isinstance(summary.get("eval") or {}, dict):
            raise UserError(f"{folder / 'summary.json'} has non-numbers at {', '.join(garbled) or 'eval'}; delete it to report "
                            "that run as partial, or rerun it")
    curve = _read_curve(folder / "metrics.csv")
    seed = config.get("seed", summary.get("seed") if summary else None)
    if not all(v is None or (_is_number(v) and float(v).is_integer()) for v in (seed, window)):
        raise UserError(f"{folder / 'config.yaml'} has a seed or metrics.window that is not a whole number; restore it from the "
                        "run's sweep or remove that run folder")
    run = Run(path=folder, env=env_label(env), algo=str(algo["name"]), seed=int(seed) if seed is not None else -1,
              window=int(window) if window is not None else None, config=config, summary=summary, curve=curve)
    if summary is None and len(curve):
        run.problem = f"no summary.json (killed or still running); its {len(curve)} windows are drawn dashed, not counted"
    elif summary is None:
        run.problem = "no summary.json and no rows in metrics.csv: it never closed a window"
    elif not len(curve) or summary["max_reward"] is None:
        run.problem = "finished without closing a window (metrics.csv has no rows): its budget was under one window"
    return run


def load_runs(dirs: list[Path]) -> list[Run]:
    folders = find_run_dirs(dirs)
    runs = [run for run in map(load_run, folders) if run is not None]
    if not runs:
        raise UserError(f"no run folders (a folder with config.yaml) under {', '.join(map(str, dirs))}; "
                        "pass the outputs/ or multirun/ folder that unified-run wrote")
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


# ---------------------------------------------------------------------------------------------
# Statistics (rliable)
# ---------------------------------------------------------------------------------------------

@contextlib.contextmanager
def seeded(seed: int):
    """numpy's global RNG seeded, and restored after. rliable 1.2's StratifiedBootstrap draws its
    resamples with np.random.choice, whatever random_state it is given, so this is what seeds it."""
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def interval_estimates(score_dict: dict[str, np.ndarray], func, reps: int, seed: int):
    """rliable's stratified bootstrap (percentile, 95%), seeded: `library.get_interval_estimates` as is."""
    from rliable import library

    with seeded(seed):
        return library.get_interval_estimates(score_dict, func, reps=reps, confidence_interval_size=CI)


def aggregate_func(scores: np.ndarray) -> np.ndarray:
    from rliable import metrics

    return np.array([metrics.aggregate_median(scores), metrics.aggregate_iqm(scores), metrics.aggregate_mean(scores)])


def mean_and_ci(values: np.ndarray, reps: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs (axis 0) of a (runs, k) matrix, with its bootstrap interval per column."""
    point, ci = interval_estimates({"x": values[:, None] if values.ndim == 1 else values},
                                   lambda x: x.mean(axis=0), reps, seed)
    return point["x"], ci["x"][0], ci["x"][1]


# ---------------------------------------------------------------------------------------------
# Learning curves
# ---------------------------------------------------------------------------------------------

AXES = {"seconds": (1, "training seconds"), "frames": (0, "environment steps (frames)")}


def mean_curve(runs: list[Run], axis: str, reps: int, seed: int):
    """The seeds' curves resampled (linearly) onto a common grid over the span all of them cover:
    (grid, mean, low, high), or None when they share no span."""
    col = AXES[axis][0]
    curves = [r.curve for r in runs if len(r.curve)]
    if not curves:
        return None
    lo, hi = max(c[0, col] for c in curves), min(c[-1, col] for c in curves)
    if lo > hi:
        return None
    grid = np.linspace(lo, hi, GRID_POINTS) if hi > lo else np.array([lo])
    ys = np.stack([np.interp(grid, c[:, col], c[:, 2]) for c in curves])
    if len(curves) == 1:
        return grid, ys[0], ys[0], ys[0]
    point, ci = interval_estimates({"x": ys[:, None, :]}, lambda x: x.mean(axis=0)[0], reps, seed)
    return grid, point["x"], ci["x"][0], ci["x"][1]


def _colors(algos: list[str]) -> dict[str, tuple]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    return {algo: cmap(i % 10) for i, algo in enumerate(algos)}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_curves(groups: dict[tuple[str, str], list[Run]], axis: str, path: Path, colors: dict, reps: int, seed: int) -> None:
    """The thesis's figure: reward per window against training seconds (or frames), one line per
    algorithm (mean over seeds, shaded 95% bootstrap CI), one subplot per env."""
    plt = _pyplot()
    envs = sorted({env for env, _ in groups})
    ncols = min(3, len(envs))
    nrows = math.ceil(len(envs) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(6.0 * ncols, 4.2 * nrows), squeeze=False)
    col, xlabel = AXES[axis]
    for ax, env in zip(axes.flat, envs):
        windows = set()
        for (g_env, algo), runs in sorted(groups.items()):
            if g_env != env:
                continue
            color = colors[algo]
            complete = [r for r in runs if r.complete]
            windows.update(r.window for r in runs)
            curve = mean_curve(complete, axis, reps, seed)
            for r in complete:  # each seed, faint, over its whole length (plain when there is no mean to draw)
                ax.plot(r.curve[:, col], r.curve[:, 2], color=color, alpha=0.25 if curve is not None else 0.9,
                        linewidth=0.8, marker="." if len(r.curve) < 20 else None)
            if curve is None and complete:
                ax.lines[-1].set_label(f"{algo} ({len(complete)} seeds, no common span: no mean)")
            if curve is not None:
                grid, mean, low, high = curve
                label = f"{algo} (mean of {len(complete)} seed{'s' if len(complete) != 1 else ''})"
                ax.plot(grid, mean, color=color, linewidth=2.0, label=label, marker="o" if len(grid) == 1 else None)
                if len(complete) > 1:
                    ax.fill_between(grid, low, high, color=color, alpha=0.2, linewidth=0)
            for r in runs:
                if not r.complete and len(r.curve):
                    ax.plot(r.curve[:, col], r.curve[:, 2], color=color, linestyle="--", linewidth=1.2,
                            label=f"{algo} seed {r.seed}: partial")
        unit = f"{windows.pop()} interactions" if len(windows) == 1 and None not in windows else "window"
        ax.set_title(env)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"reward per {unit}")
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8)
    for ax in list(axes.flat)[len(envs):]:
        ax.set_visible(False)
    fig.suptitle(f"Reward per window against {xlabel}\nmean over seeds; shaded: its 95% bootstrap CI; faint: each seed; "
                 "dashed: partial runs", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# The thesis's table
# ---------------------------------------------------------------------------------------------

def table_rows(groups: dict[tuple[str, str], list[Run]], reps: int, seed: int) -> list[dict]:
    """One row per (env, algo): mean and 95% bootstrap CI over its complete runs of each summary.json number."""
    thesis = thesis_results()
    rows = []
    for (env, algo), runs in sorted(groups.items()):
        complete = [r for r in runs if r.complete]
        row = {"env": env, "algo": algo, "seeds": len(complete), "seed_list": [r.seed for r in complete],
               "partial": len(runs) - len(complete), "thesis": thesis.get((env, algo))}
        if complete:
            values = np.array([[float(r.summary[key]) * scale for key, _, scale, _ in TABLE_COLUMNS] for r in complete])
            mean, low, high = mean_and_ci(values, reps, seed)
            for i, (key, *_rest) in enumerate(TABLE_COLUMNS):
                row[key] = (float(mean[i]), float(low[i]), float(high[i]))
        rows.append(row)
    return rows


def _cell(value: Optional[tuple], spec: str, seeds: int) -> str:
    if value is None:
        return "-"
    mean, low, high = value
    return format(mean, spec) if seeds < 2 else f"{mean:{spec}} [{low:{spec}}, {high:{spec}}]"


def table_cells(rows: list[dict]) -> tuple[list[str], list[list[str]]]:
    header = ["env", "algorithm", "seeds", *(title for _, title, _, _ in TABLE_COLUMNS)]
    body = []
    for row in rows:
        seeds = f"{row['seeds']}" + (f" (+{row['partial']} incomplete)" if row['partial'] else "")
        body.append([row["env"], row["algo"], seeds, *(_cell(row.get(key), spec, row["seeds"]) for key, _, _, spec in TABLE_COLUMNS)])
        if row["thesis"]:
            t = row["thesis"]
            body.append([row["env"], f"{row['algo']} (thesis, Table {t['table']})", "1",
                         *(str(t[THESIS_KEYS[key]]) for key, *_ in TABLE_COLUMNS)])
    return header, body


def write_table_csv(rows: list[dict], path: Path) -> None:
    fields = ["env", "algo", "seeds", "seed_list", "partial_runs"]
    for key, *_ in TABLE_COLUMNS:
        name = CSV_NAMES[key]
        fields += [name, f"{name}_low", f"{name}_high"]
    fields += ["thesis_table", *(f"thesis_{CSV_NAMES[key]}" for key, *_ in TABLE_COLUMNS)]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        for row in rows:
            out = {"env": row["env"], "algo": row["algo"], "seeds": row["seeds"],
                   "seed_list": " ".join(map(str, row["seed_list"])), "partial_runs": row["partial"]}
            for key, *_ in TABLE_COLUMNS:
                name = CSV_NAMES[key]
                if key in row:
                    out[name], out[f"{name}_low"], out[f"{name}_high"] = (repr(v) for v in row[key])
            if row["thesis"]:
                out["thesis_table"] = row["thesis"]["table"]
                for key, *_ in TABLE_COLUMNS:
                    out[f"thesis_{CSV_NAMES[key]}"] = row["thesis"][THESIS_KEYS[key]]
            writer.writerow(out)


# ---------------------------------------------------------------------------------------------
# Aggregates across seeds and envs (rliable)
# ---------------------------------------------------------------------------------------------

@dataclass
class Normalisation:
    env: str
    low: float
    high: float
    how: str  # "thesis Table N (ALGO)" or "min-max across runs"


def normalisations(runs: list[Run], score: str) -> dict[str, Normalisation]:
    """Per env: the thesis's best max reward on it (Tables 5-11) when the thesis reports that env and
    every run used its 1000-interaction window; else the min and max score over all its runs."""
    thesis = thesis_results()
    out = {}
    for env in sorted({r.env for r in runs}):
        env_runs = [r for r in runs if r.env == env and r.complete]
        if not env_runs:
            continue
        refs = [(float(row["max_reward"]), row) for (t_env, _), row in thesis.items() if t_env == env]
        if refs and all(r.window == 1000 for r in env_runs):
            best, row = max(refs, key=lambda x: x[0])
            out[env] = Normalisation(env, 0.0, best, f"thesis Table {row['table']} max ({row['algorithm']})")
        else:
            scores = [run_score(r, score) for r in env_runs]
            out[env] = Normalisation(env, min(scores), max(scores), "min-max across runs")
    return out


def run_score(run: Run, score: str) -> float:
    return float(run.summary["max_reward"]) if score == "max" else run.final_reward


def normalise(value: float, norm: Normalisation) -> float:
    if norm.high == norm.low:
        return 1.0  # every run scored the same: all at the best
    return (value - norm.low) / (norm.high - norm.low)


@dataclass
class Aggregates:
    score: str
    norms: dict[str, Normalisation]
    matrices: dict[str, np.ndarray]  # algo -> (runs, envs) normalised scores, seeds ascending, envs sorted
    envs: dict[str, list[str]]  # algo -> the envs (columns) of its matrix
    used: set = field(default_factory=set)  # ids of the runs in the matrices
    dropped: list[Run] = field(default_factory=list)  # complete runs beyond the fewest seeds on an env
    point: dict = field(default_factory=dict)
    interval: dict = field(default_factory=dict)
    taus: Optional[np.ndarray] = None
    profiles: dict = field(default_factory=dict)
    profile_cis: dict = field(default_factory=dict)


def aggregates(runs: list[Run], score: str, reps: int, seed: int) -> Aggregates:
    """IQM, median and mean of normalised scores per algorithm across its envs and seeds (rliable's
    stratified bootstrap), and its performance profile. rliable needs as many runs on every env of
    an algorithm: each env keeps its lowest seeds, up to the fewest any of them has."""
    from rliable import library

    norms = normalisations(runs, score)
    agg = Aggregates(score=score, norms=norms, matrices={}, envs={})
    complete = [r for r in runs if r.complete]
    for algo in sorted({r.algo for r in complete}):
        by_env = {env: [r for r in complete if r.algo == algo and r.env == env] for env in sorted(norms)}
        by_env = {env: rs for env, rs in by_env.items() if rs}
        n = min(len(rs) for rs in by_env.values())
        matrix = np.array([[normalise(run_score(rs[i], score), norms[env]) for env, rs in by_env.items()] for i in range(n)])
        agg.matrices[algo], agg.envs[algo] = matrix, list(by_env)
        for rs in by_env.values():
            agg.used.update(id(r) for r in rs[:n])
            agg.dropped.extend(rs[n:])
    if not agg.matrices:
        return agg
    agg.point, agg.interval = interval_estimates(agg.matrices, aggregate_func, reps, seed)
    everything = np.concatenate([m.ravel() for m in agg.matrices.values()])
    agg.taus = np.linspace(min(0.0, everything.min()), max(1.0, everything.max()), 101)
    with seeded(seed):
        agg.profiles, agg.profile_cis = library.create_performance_profile(agg.matrices, agg.taus, reps=reps,
                                                                           confidence_interval_size=CI)
    return agg


def aggregate_cells(agg: Aggregates) -> tuple[list[str], list[list[str]]]:
    header = ["algorithm", "envs", "runs per env", "IQM [95% CI]", "median [95% CI]", "mean [95% CI]"]
    body = []
    for algo, matrix in agg.matrices.items():
        cells = []
        for i, name in enumerate(AGGREGATES):
            p, (lo, hi) = agg.point[algo][i], agg.interval[algo][:, i]
            cells.append((name, f"{p:.3f} [{lo:.3f}, {hi:.3f}]"))
        cells = dict(cells)
        body.append([algo, ", ".join(agg.envs[algo]), str(matrix.shape[0]), cells["iqm"], cells["median"], cells["mean"]])
    return header, body


def write_aggregates_csv(agg: Aggregates, path: Path) -> None:
    fields = ["algo", "score", "envs", "runs_per_env"] + [f"{a}{s}" for a in AGGREGATES for s in ("", "_low", "_high")]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        for algo, matrix in agg.matrices.items():
            row = {"algo": algo, "score": agg.score, "envs": " ".join(agg.envs[algo]), "runs_per_env": matrix.shape[0]}
            for i, name in enumerate(AGGREGATES):
                row[name] = repr(float(agg.point[algo][i]))
                row[f"{name}_low"], row[f"{name}_high"] = (repr(float(v)) for v in agg.interval[algo][:, i])
            writer.writerow(row)


def write_scores_csv(runs: list[Run], agg: Aggregates, path: Path) -> None:
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["env", "algo", "seed", "run", "score", "norm_low", "norm_high", "normalisation", "normalised", "in_aggregate"])
        for r in runs:
            if not r.complete:
                continue
            norm = agg.norms[r.env]
            value = run_score(r, agg.score)
            writer.writerow([r.env, r.algo, r.seed, str(r.path), repr(value), repr(norm.low), repr(norm.high), norm.how,
                             repr(normalise(value, norm)), id(r) in agg.used])


def plot_profile(agg: Aggregates, path: Path, colors: dict) -> None:
    from rliable import plot_utils

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    plot_utils.plot_performance_profiles(agg.profiles, agg.taus, performance_profile_cis=agg.profile_cis, ax=ax,
                                         colors={a: colors[a] for a in agg.profiles},
                                         xlabel=r"normalised score ($\tau$)", ylabel=r"fraction of runs with score > $\tau$")
    ax.legend(fontsize=9)
    ax.set_title(f"Performance profile ({agg.score} window reward, normalised per env; shaded: 95% CI)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_aggregates(agg: Aggregates, path: Path, colors: dict) -> None:
    from rliable import plot_utils

    plt = _pyplot()
    algos = list(agg.matrices)
    fig, _ = plot_utils.plot_interval_estimates(agg.point, {a: agg.interval[a] for a in algos},
                                                metric_names=[a.upper() if a == "iqm" else a.capitalize() for a in AGGREGATES],
                                                algorithms=algos, colors={a: colors[a] for a in algos},
                                                xlabel="normalised score", subfigure_width=3.6, row_height=0.5,
                                                xlabel_y_coordinate=-0.5 / max(1, len(algos)) - 0.1)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# Rerun
# ---------------------------------------------------------------------------------------------

def write_rerun(runs: list[Run], path: Path) -> None:
    """Each run's curve as rr.Scalars under /reward/ENV/ALGO/seed_N on the frames (sequence) and
    train_time (duration) timelines, as the rerun logger logs a live run."""
    import rerun as rr
    import rerun.blueprint as rrb

    envs = sorted({r.env for r in runs})
    blueprint = rrb.Blueprint(
        rrb.Grid(*(rrb.TimeSeriesView(origin=rr.new_entity_path(["reward", env]), name=env) for env in envs)),
        rrb.TimePanel(timeline="train_time"), collapse_panels=True)
    rec = rr.RecordingStream("unified", recording_id="unified-report")
    rec.save(path, default_blueprint=blueprint)
    for run in runs:
        if not len(run.curve):
            continue
        entity = rr.new_entity_path(["reward", run.env, run.algo, run.entity])
        rec.send_columns(entity,
                         indexes=[rr.TimeColumn("frames", sequence=run.curve[:, 0].astype(np.int64)),
                                  rr.TimeColumn("train_time", duration=run.curve[:, 1])],
                         columns=rr.Scalars.columns(scalars=run.curve[:, 2]))
    rec.flush()
    rec.disconnect()


# ---------------------------------------------------------------------------------------------
# Markdown and HTML
# ---------------------------------------------------------------------------------------------

def md_table(header: list[str], body: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in body]
    return "\n".join(lines)


def html_table(header: list[str], body: list[list[str]]) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in header)
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in body)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>"


def _display(path: Path) -> str:
    try:
        return str(path.relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def problem_lines(runs: list[Run]) -> list[str]:
    return [f"{_display(r.path)} ({r.env}, {r.algo}, seed {r.seed}): {r.problem}" for r in runs if not r.complete]


@dataclass
class Report:
    out: Path
    runs: list[Run]
    files: dict[str, Path]
    problems: list[str]
    notes: list[str]
    aggregates: Aggregates


def build_report(dirs: list[Path], out: Path, rerun: bool = False, score: str = "max", reps: int = 2000, seed: int = 0) -> Report:
    """Reads the runs under `dirs` and writes the report into `out` (a new or empty folder)."""
    if reps < 1:
        raise UserError(f"--reps {reps}: the bootstrap needs at least 1 replication (2000 is usual)")
    runs = load_runs([Path(d) for d in dirs])
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UserError(f"report folder {out} already exists and is not empty; pass --out NEW_FOLDER or remove it")
    groups = group_runs(runs)
    colors = _colors(sorted({r.algo for r in runs}))
    notes = []
    for (env, algo), g_runs in sorted(groups.items()):
        for key, values in pooled_differences(g_runs).items():
            notes.append(f"{algo} on {env} pools runs that differ in {key}: {', '.join(values)}")
    agg = aggregates(runs, score, reps, seed)
    for r in agg.dropped:
        notes.append(f"{_display(r.path)} ({r.env}, {r.algo}, seed {r.seed}) is left out of the aggregates: "
                     f"{r.algo} has fewer complete seeds on another env (rliable needs as many on each)")

    out.mkdir(parents=True, exist_ok=True)
    files = {name: out / name for name in ("curves_time.png", "curves_frames.png", "table.md", "table.csv", "scores.csv",
                                           "aggregates.csv", "profile.png", "aggregates.png", "report.md", "report.html")}
    plot_curves(groups, "seconds", files["curves_time.png"], colors, reps, seed)
    plot_curves(groups, "frames", files["curves_frames.png"], colors, reps, seed)
    rows = table_rows(groups, reps, seed)
    table = table_cells(rows)
    files["table.md"].write_text(md_table(*table) + "\n")
    write_table_csv(rows, files["table.csv"])
    write_scores_csv(runs, agg, files["scores.csv"])
    if agg.matrices:
        write_aggregates_csv(agg, files["aggregates.csv"])
        plot_profile(agg, files["profile.png"], colors)
        plot_aggregates(agg, files["aggregates.png"], colors)
    else:
        for name in ("aggregates.csv", "profile.png", "aggregates.png"):
            del files[name]
        notes.append("no complete run: no aggregates or performance profile")
    if rerun:
        files["report.rrd"] = out / "report.rrd"
        write_rerun(runs, files["report.rrd"])
    problems = problem_lines(runs)
    sections = _sections(runs, dirs, rows, table, agg, problems, notes, score, reps, seed)
    files["report.md"].write_text(_markdown(sections, files))
    files["report.html"].write_text(_html(sections, files))
    return Report(out=out, runs=runs, files=files, problems=problems, notes=notes, aggregates=agg)


def _all_runs_table(runs: list[Run]) -> str:
    from unified.metrics.thesis import format_table

    summaries = [{**r.summary, "env": r.env, "algo": f"{r.algo} (seed {r.seed})", "eval": r.summary.get("eval") or {"max_reward": None}}
                 for r in runs if r.complete]
    return format_table(summaries) if summaries else ""


def _sections(runs, dirs, rows, table, agg, problems, notes, score, reps, seed) -> dict:
    complete = sum(r.complete for r in runs)
    intro = (f"{len(runs)} runs ({complete} complete, {len(runs) - complete} missing or partial) under "
             f"{', '.join(map(str, dirs))}; built {datetime.now():%Y-%m-%d %H:%M}. Intervals: 95% percentile stratified "
             f"bootstrap CIs across seeds (rliable, {reps} replications, seed {seed}). See docs/reports.md.")
    norm_body = [[n.env, n.how, f"{n.low:g}", f"{n.high:g}"] for n in agg.norms.values()]
    score_name = "max window reward (summary.json)" if score == "max" else "last closed window's reward (metrics.csv)"
    return {"intro": intro, "table": table, "agg": aggregate_cells(agg) if agg.matrices else None,
            "norm": (["env", "normalisation", "0 at", "1 at"], norm_body), "score": score_name,
            "problems": problems, "notes": notes, "all_runs": _all_runs_table(runs)}


def _markdown(s: dict, files: dict) -> str:
    parts = ["# unified report", "", s["intro"], "",
             "## Learning curves (thesis Figures 14-22)", "",
             "Reward per window, mean over seeds on a common grid; shaded: 95% bootstrap CI of the mean; faint: each seed; "
             "dashed: partial runs.", "",
             "![reward against training seconds](curves_time.png)", "", "![reward against frames](curves_frames.png)", "",
             "## Results table (thesis Tables 5-11)", "",
             "Mean [95% bootstrap CI] over each group's complete runs, from their summary.json; the thesis's row below ours.", "",
             md_table(*s["table"]), ""]
    parts += ["## Aggregates across seeds and envs (rliable)", ""]
    if s["agg"]:
        parts += [f"Score: {s['score']}, normalised per env as below.", "", md_table(*s["agg"]), "",
                  "![aggregate estimates](aggregates.png)", "", "![performance profile](profile.png)", "",
                  md_table(*s["norm"]), ""]
    else:
        parts += ["No complete run to aggregate.", ""]
    parts += ["## Missing or partial runs", ""]
    parts += [f"- {p}" for p in s["problems"]] or ["None."]
    parts += [""]
    if s["notes"]:
        parts += ["## Notes", ""] + [f"- {n}" for n in s["notes"]] + [""]
    if s["all_runs"]:
        parts += ["## All complete runs", "", s["all_runs"], ""]
    if "report.rrd" in files:
        parts += ["Interactive curves: `rerun report.rrd`.", ""]
    return "\n".join(parts)


_CSS = ("body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}"
        "table{border-collapse:collapse;margin:1em 0;font-size:0.9em}th,td{border:1px solid #ccc;padding:4px 8px;text-align:left}"
        "th{background:#f3f3f3}img{max-width:100%;display:block;margin:1em 0}.problem{color:#a40000}")


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _html(s: dict, files: dict) -> str:
    esc = html.escape
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>unified report</title><style>{_CSS}</style></head><body>",
             "<h1>unified report</h1>", f"<p>{esc(s['intro'])}</p>",
             "<h2>Learning curves (thesis Figures 14-22)</h2>",
             "<p>Reward per window, mean over seeds on a common grid; shaded: 95% bootstrap CI of the mean; faint: each seed; "
             "dashed: partial runs.</p>",
             _img(files["curves_time.png"], "reward against training seconds"),
             _img(files["curves_frames.png"], "reward against frames"),
             "<h2>Results table (thesis Tables 5-11)</h2>",
             "<p>Mean [95% bootstrap CI] over each group's complete runs, from their summary.json; the thesis's row below ours.</p>",
             html_table(*s["table"]), "<h2>Aggregates across seeds and envs (rliable)</h2>"]
    if s["agg"]:
        parts += [f"<p>Score: {esc(s['score'])}, normalised per env as below.</p>", html_table(*s["agg"]),
                  _img(files["aggregates.png"], "aggregate estimates"), _img(files["profile.png"], "performance profile"),
                  html_table(*s["norm"])]
    else:
        parts += ["<p>No complete run to aggregate.</p>"]
    parts += ["<h2>Missing or partial runs</h2>"]
    if s["problems"]:
        parts += ["<ul>"] + [f"<li class='problem'>{esc(p)}</li>" for p in s["problems"]] + ["</ul>"]
    else:
        parts += ["<p>None.</p>"]
    if s["notes"]:
        parts += ["<h2>Notes</h2><ul>"] + [f"<li>{esc(n)}</li>" for n in s["notes"]] + ["</ul>"]
    if s["all_runs"]:
        lines = [ln for ln in s["all_runs"].splitlines() if not ln.startswith("|---")]
        cells = [[c.strip() for c in ln.strip().strip("|").split("|")] for ln in lines]
        parts += ["<h2>All complete runs</h2>", html_table(cells[0], cells[1:])]
    if "report.rrd" in files:
        parts += ["<p>Interactive curves: <code>rerun report.rrd</code>.</p>"]
    parts += ["</body></html>"]
    return "\n".join(parts)


# ---------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------

def main(argv: Optional[list[str]] = None) -> None:
    parser = argparse.ArgumentParser(
        prog="unified-report",
        description="The thesis's learning curves and results table, and rliable aggregates, from unified-run folders.")
    parser.add_argument("dirs", nargs="+", metavar="DIR", help="run folders, sweep folders, or folders above them")
    parser.add_argument("--out", default="report", help="report folder, new or empty (default: ./report)")
    parser.add_argument("--rerun", action="store_true", help="also write report.rrd, the curves as a Rerun recording")
    parser.add_argument("--score", choices=("max", "final"), default="max",
                        help="per-run score for the aggregates: the max window reward (default) or the last window's")
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap replications (default 2000)")
    parser.add_argument("--seed", type=int, default=0, help="bootstrap seed (default 0)")
    args = parser.parse_args(argv)
    try:
        report = build_report(args.dirs, Path(args.out), rerun=args.rerun, score=args.score, reps=args.reps, seed=args.seed)
    except UserError as err:
        print(f"unified-report: error: {err}", file=sys.stderr)
        sys.exit(2)
    for line in report.problems:
        print(f"unified-report: missing or partial run: {line}", file=sys.stderr)
    for line in report.notes:
        print(f"unified-report: note: {line}", file=sys.stderr)
    print(f"report: {report.files['report.html']} ({len(report.runs)} runs)")


if __name__ == "__main__":
    main()
