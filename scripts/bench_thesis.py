"""The thesis's result tables (5, 6, 8, 10, 11) rerun here, beside the thesis's own numbers.

For each RL algorithm of the table, K seeds of its preset (conf/experiment/thesis_<env>_<algo>.yaml,
the thesis's hyperparameters, or with --tuned thesis_<env>_<algo>_tuned.yaml, ours), each trained for
the thesis's wall-clock budget (train.seconds of the preset) or --seconds. Per algorithm, medians over
the seeds of the thesis's metrics (section 4.1: max reward over the 1000-step windows, steps and
training time to its first maximum, mean step duration), how many seeds reached the thesis's max
reward, when they first did (from each run's metrics.csv), and that time against the thesis's time
to its max. The thesis's imitation-learning rows (GAIL, DAgger, BC) print "not built".

Then a learning-curve plot like the thesis's Figures 14-22: reward per window against training
seconds, one line per algorithm (mean over seeds, min-max shaded), the thesis's max marked with a
star at its time to max. Everything lands in --out (default: a fresh folder under bench/):
    <out>/<algo>/seed<k>/   each run's folder (config.yaml, summary.json, metrics.csv, updates.csv;
                            checkpoints removed unless --keep-checkpoints)
    <out>/table.md          the printed table
    <out>/results.json      the per-seed summaries and the medians
    <out>/table<T>.png      the curves
Running again with the same --out reuses the runs that finished (their summary.json), so an
interrupted bench continues; the curves and table can be redrawn from the folders.

    .venv/bin/python scripts/bench_thesis.py --table 5                       # 4 algos x 5 seeds x 150 s
    .venv/bin/python scripts/bench_thesis.py --table 5 --tuned --seconds 30 --seeds 3
    .venv/bin/python scripts/bench_thesis.py --table 8 --algos ddpg --seeds 1 --extra device=cuda
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import statistics
import sys
import time
from pathlib import Path
from typing import Optional

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

PRESETS = ROOT / "conf" / "experiment"
TABLE_ENVS = {"5": "cartpole_seed", "6": "catch", "8": "ballbalance", "10": "halfcheetah", "11": "driving"}
IMITATION = {"gail", "gail_without_bc", "dagger", "bc"}  # imitation learning: not built yet
FRAMES = 1_000_000_000  # frame budget of every run: never binds before the wall clock
TIE = 1e-9  # a window within this of the thesis's max counts as reaching it


def preset_name(env: str, algo: str, tuned: bool) -> str:
    return f"thesis_{env}_{algo}" + ("_tuned" if tuned else "")


def read_curve(run_dir: Path) -> list[tuple[int, float, float]]:
    """(frames, seconds, reward) of each closed training window (metrics.csv)."""
    path = Path(run_dir) / "metrics.csv"
    if not path.is_file():
        return []
    with open(path) as fh:
        return [(int(r["frames"]), float(r["seconds"]), float(r["reward"])) for r in csv.DictReader(fh)]


def first_reaching(curve: list[tuple[int, float, float]], level: float) -> Optional[tuple[int, float]]:
    """(frames, seconds) of the first window whose reward reached `level`, or None."""
    for frames, seconds, reward in curve:
        if reward >= level - TIE:
            return frames, seconds
    return None


def median(values) -> Optional[float]:
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def fmt(value: Optional[float], spec: str) -> str:
    return "-" if value is None else format(value, spec)


def run_one(preset: str, seed: int, seconds: Optional[float], run_dir: Path, extra: list[str], eval_every: int,
            keep_checkpoints: bool) -> tuple[dict, bool]:
    """Trains one seed of `preset` in `run_dir` (or reuses the finished run there); (summary, reused)."""
    from omegaconf import OmegaConf

    from unified.config import compose_config
    from unified.experiment import run_experiment

    # train.frames on the command line as well as in the presets: the wall clock is what ends every run
    overrides = [f"experiment={preset}", f"seed={seed}", f"train.frames={FRAMES}", f"eval.every={eval_every}",
                 "checkpoint.every=1000000000000", "progress=none", *([f"train.seconds={seconds}"] if seconds is not None else []), *extra]
    cfg = compose_config(overrides)
    summary_path = run_dir / "summary.json"
    if summary_path.is_file():
        saved, now = OmegaConf.load(run_dir / "config.yaml"), OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
        for c in (saved, now):
            c.pop("progress", None)
        if saved != now:
            raise SystemExit(f"{run_dir} holds a finished run of another config; pass another --out")
        return json.loads(summary_path.read_text()), True
    if run_dir.exists():
        shutil.rmtree(run_dir)  # an interrupted run: start it again
    summary = run_experiment(cfg, run_dir)
    if not keep_checkpoints:
        shutil.rmtree(run_dir / "checkpoints", ignore_errors=True)  # replay buffers can be GBs
    return summary, False


def aggregate(runs: list[dict], thesis: dict) -> dict:
    """Medians over seeds, and the seeds reaching the thesis's max (from their curves)."""
    reached = [r["reached_thesis_max"] for r in runs if r["reached_thesis_max"] is not None]
    agg = {
        "seeds": len(runs),
        "max_reward": median([r["summary"]["max_reward"] for r in runs]),
        "steps_to_max_thousand": median([None if r["summary"]["steps_to_max"] is None else r["summary"]["steps_to_max"] / 1000 for r in runs]),
        "time_to_max_s": median([r["summary"]["time_to_max"] for r in runs]),
        "mean_step_ms": median([r["summary"]["mean_step_ms"] for r in runs]),
        "frames": median([r["summary"]["frames"] for r in runs]),
        "seeds_at_thesis_max": len(reached),
        "time_to_thesis_max_s": median([s for _, s in reached]),
        "steps_to_thesis_max_thousand": median([f / 1000 for f, _ in reached]),
    }
    ours = agg["time_to_thesis_max_s"]
    agg["speedup_vs_thesis"] = float(thesis["time_to_max_s"]) / ours if ours else None
    return agg


def ratio_text(speedup: Optional[float]) -> str:
    if speedup is None:
        return "not reached"
    return f"{speedup:.1f}x faster" if speedup >= 1 else f"{1 / speedup:.1f}x slower"


def format_rows(table: str, rows: list[dict], results: dict[str, dict], tuned: bool) -> str:
    env = TABLE_ENVS[table]
    kind = "ours (tuned presets, *_tuned)" if tuned else "the thesis's hyperparameters (thesis_* presets)"
    lines = [f"## Thesis Table {table} ({env}) rerun with {kind}: medians over seeds\n",
             "max reward = best 1000-step window; seeds at max = seeds whose best window reached the thesis's max; "
             "time to thesis max = median training seconds at which those seeds first did; "
             "vs thesis = the thesis's time to max over ours to the same reward.\n",
             "| algorithm | seeds | max reward | seeds at thesis max | steps to max (k) | time to max (s) | mean step (ms) "
             "| time to thesis max (s) | thesis: max / steps (k) / time (s) / step (ms) | vs thesis |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        algo = row["algorithm"]
        theirs = f"{row['max_reward']} / {row['steps_to_max_thousand']} / {row['time_to_max_s']} / {row['mean_step_ms']}"
        res = results.get(algo)
        if res is None or "status" in res:
            status = "not built" if res is None else res["status"]
            lines.append(f"| {algo} | {status} | - | - | - | - | - | - | {theirs} | - |")
            continue
        a = res["aggregate"]
        lines.append(f"| {algo} | {a['seeds']} | {fmt(a['max_reward'], '.1f')} | {a['seeds_at_thesis_max']}/{a['seeds']} "
                     f"| {fmt(a['steps_to_max_thousand'], '.1f')} | {fmt(a['time_to_max_s'], '.1f')} | {fmt(a['mean_step_ms'], '.3f')} "
                     f"| {fmt(a['time_to_thesis_max_s'], '.1f')} | {theirs} | {ratio_text(a['speedup_vs_thesis'])} |")
    return "\n".join(lines)


def plot_curves(table: str, rows: list[dict], results: dict[str, dict], path: Path, tuned: bool) -> Path:
    """Reward per window against training seconds; mean over seeds, min-max shaded; thesis max starred."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(8, 5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    drawn = 0
    for i, row in enumerate(r for r in rows if r["algorithm"] in results and "status" not in results[r["algorithm"]]):
        algo, color = row["algorithm"], colors[drawn % len(colors)]
        drawn += 1
        curves = [np.array([(s, r) for _, s, r in run["curve"]]) for run in results[algo]["runs"] if run["curve"]]
        if curves:
            end = max(c[-1, 0] for c in curves)
            grid = np.linspace(0.0, end, 400)
            # each seed between its first and last window; NaN outside
            ys = np.stack([np.where((grid >= c[0, 0]) & (grid <= c[-1, 0]), np.interp(grid, c[:, 0], c[:, 1]), np.nan) for c in curves])
            have = ~np.all(np.isnan(ys), axis=0)
            g, y = grid[have], ys[:, have]
            ax.plot(g, np.nanmean(y, axis=0), color=color, label=f"{algo} (ours, {len(curves)} seeds)")
            if len(curves) > 1:
                ax.fill_between(g, np.nanmin(y, axis=0), np.nanmax(y, axis=0), color=color, alpha=0.2, linewidth=0)
            if len(g) == 1:  # a single window: a line needs two points
                ax.scatter(g, np.nanmean(y, axis=0), color=color)
        ax.scatter([float(row["time_to_max_s"])], [float(row["max_reward"])], marker="*", s=160, color=color,
                   edgecolors="black", linewidths=0.5, zorder=5, label=f"{algo} thesis max at its time to max")
    ax.set_xlabel("training time (s)")
    ax.set_ylabel("reward per 1000-step window")
    which = "tuned presets" if tuned else "thesis hyperparameters"
    ax.set_title(f"Thesis Table {table}: {TABLE_ENVS[table]}, {which}")
    ax.grid(alpha=0.3)
    if drawn:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: Optional[list[str]] = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--table", required=True, choices=sorted(TABLE_ENVS, key=int))
    parser.add_argument("--seconds", type=float, default=None, help="training budget per run (default: the thesis's, from the preset)")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per algorithm (default: 5 for table 5, else 3)")
    parser.add_argument("--tuned", action="store_true", help="our presets (thesis_<env>_<algo>_tuned) instead of the thesis's")
    parser.add_argument("--algos", nargs="+", default=None, help="only these rows of the table (e.g. ppo dqn reinforce_lstm)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: a fresh one under bench/)")
    parser.add_argument("--extra", nargs="*", default=[], help="more overrides for every run, e.g. device=cuda")
    parser.add_argument("--eval-every", type=int, default=0, help="eval.every for every run (default 0: no evaluations)")
    parser.add_argument("--keep-checkpoints", action="store_true", help="keep each run's final checkpoint (and replay buffer)")
    args = parser.parse_args(argv)

    from unified.metrics.thesis import result_rows

    table, env = args.table, TABLE_ENVS[args.table]
    seeds = args.seeds if args.seeds is not None else (5 if table == "5" else 3)
    rows = result_rows(table)
    if args.algos:
        unknown = set(args.algos) - {r["algorithm"] for r in rows}
        if unknown:
            parser.error(f"--algos {sorted(unknown)}: not in Table {table} (its rows: {[r['algorithm'] for r in rows]})")
        rows = [r for r in rows if r["algorithm"] in args.algos]
    out = args.out or ROOT / "bench" / f"thesis_table{table}{'_tuned' if args.tuned else ''}_{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)

    results: dict[str, dict] = {}
    for row in rows:
        algo = row["algorithm"]
        if algo in IMITATION:
            continue  # printed as "not built"
        preset = preset_name(env, algo, args.tuned)
        if not (PRESETS / f"{preset}.yaml").is_file():
            results[algo] = {"status": f"no preset {preset}"}
            continue
        runs = []
        for seed in range(seeds):
            run_dir = out / algo / f"seed{seed}"
            summary, reused = run_one(preset, seed, args.seconds, run_dir, args.extra, args.eval_every, args.keep_checkpoints)
            curve = read_curve(run_dir)
            reached = first_reaching(curve, float(row["max_reward"]))
            runs.append({"seed": seed, "run_dir": str(run_dir), "summary": summary, "curve": curve, "reached_thesis_max": reached})
            print(f"#   {preset} seed {seed}{' (reused)' if reused else ''}: max {fmt(summary['max_reward'], '.1f')} at "
                  f"{summary['steps_to_max']} frames, {fmt(summary['time_to_max'], '.1f')} s; {summary['frames']} frames in "
                  f"{summary['seconds']:.1f} s, {fmt(summary['mean_step_ms'], '.3f')} ms/step; thesis max "
                  f"{row['max_reward']} {'reached at %.1f s' % reached[1] if reached else 'not reached'}", file=sys.stderr, flush=True)
        results[algo] = {"preset": preset, "runs": runs, "aggregate": aggregate(runs, row)}

    text = format_rows(table, rows, results, args.tuned)
    print(text, flush=True)
    (out / "table.md").write_text(text + "\n")
    (out / "results.json").write_text(json.dumps({"table": table, "env": env, "tuned": args.tuned, "seconds": args.seconds,
                                                  "seeds": seeds, "thesis": rows, "results": results}, indent=1))
    png = plot_curves(table, rows, results, out / f"table{table}.png", args.tuned)
    print(f"\nlearning curves: {png}\nrun folders, table.md, results.json: {out}", flush=True)
    return results


if __name__ == "__main__":
    main()
