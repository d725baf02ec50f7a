"""The report's numbers: rliable's seeded bootstrap intervals, the seeds' mean curves, the results
table's means, and the normalised aggregates (IQM, median, mean) with performance profiles."""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from unified.metrics.thesis import thesis_results
from unified.report.runs import Run

CI = 0.95  # coverage of every interval in the report
GRID_POINTS = 200  # points of the common time / frames grid the seeds' curves are resampled onto
# The thesis's table (Tables 5-11): summary.json key, column title, unit scale, number format.
TABLE_COLUMNS = (
    ("max_reward", "max reward", 1.0, ".1f"),
    ("steps_to_max", "steps to max (k)", 1e-3, ".1f"),
    ("time_to_max", "time to max (s)", 1.0, ".2f"),
    ("mean_step_ms", "mean step (ms)", 1.0, ".3f"),
)
# goal envs (is_success): the final evaluation's success rate (summary.json eval.last_success_rate), a column of its
# own shown where any run has it
SUCCESS_COLUMN = ("success_rate", "eval success rate", 1.0, ".2f")
AGGREGATES = ("median", "iqm", "mean")  # rliable's aggregate_median / aggregate_iqm / aggregate_mean, in this order
AXES = {"seconds": (1, "training seconds"), "frames": (0, "environment steps (frames)")}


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
    point, ci = interval_estimates(
        {"x": values[:, None] if values.ndim == 1 else values}, lambda x: x.mean(axis=0), reps, seed
    )
    return point["x"], ci["x"][0], ci["x"][1]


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


def table_rows(groups: dict[tuple[str, str], list[Run]], reps: int, seed: int) -> list[dict]:
    """One row per (env, algo): mean and 95% bootstrap CI over its complete runs of each summary.json number."""
    thesis = thesis_results()
    rows = []
    for (env, algo), runs in sorted(groups.items()):
        complete = [r for r in runs if r.complete]
        row = {
            "env": env,
            "algo": algo,
            "seeds": len(complete),
            "seed_list": [r.seed for r in complete],
            "partial": len(runs) - len(complete),
            "thesis": thesis.get((env, algo)),
        }
        if complete:
            values = np.array([[float(r.summary[key]) * scale for key, _, scale, _ in TABLE_COLUMNS] for r in complete])
            mean, low, high = mean_and_ci(values, reps, seed)
            for i, (key, *_rest) in enumerate(TABLE_COLUMNS):
                row[key] = (float(mean[i]), float(low[i]), float(high[i]))
        succeeded = [rate for rate in map(success_rate, complete) if rate is not None]
        if succeeded:
            mean, low, high = mean_and_ci(np.array(succeeded)[:, None], reps, seed)
            row["success_rate"] = (float(mean[0]), float(low[0]), float(high[0]))
        rows.append(row)
    return rows


def success_rate(run: Run) -> Optional[float]:
    """The run's final evaluation success rate (a goal env's), or None where its env reports none."""
    value = ((run.summary or {}).get("eval") or {}).get("last_success_rate")
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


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
        matrix = np.array(
            [[normalise(run_score(rs[i], score), norms[env]) for env, rs in by_env.items()] for i in range(n)]
        )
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
        agg.profiles, agg.profile_cis = library.create_performance_profile(
            agg.matrices, agg.taus, reps=reps, confidence_interval_size=CI
        )
    return agg
