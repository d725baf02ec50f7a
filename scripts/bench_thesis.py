r"""The thesis's result tables (5, 6, 8, 10, 11) rerun here, beside the thesis's own numbers.

For each RL algorithm of the table, K seeds of its preset (conf/experiment/thesis_<env>_<algo>.yaml,
the thesis's hyperparameters, or with --tuned thesis_<env>_<algo>_tuned.yaml, ours), each trained for
the thesis's wall-clock budget (train.seconds of the preset) or --seconds. Per algorithm, medians over
the seeds of the thesis's metrics (section 4.1: max reward over the 1000-step windows, steps and
training time to its first maximum, mean step duration), how many seeds reached the thesis's max
reward, when they first did (from each run's metrics.csv), and that time against the thesis's time
to its max.

The imitation-learning rows (GAIL, GAIL w/o BC, DAgger: presets thesis_<env>_<algo>[_tuned], with
algo.dataset=) learn from demonstrations of our own expert, as many interactions as the thesis's
datasets (Tables 4, 7, 9: 100k, --record-frames): --dataset PATH (a dataset folder, or the mode=record
run folder holding one), or --expert RUN_DIR (a trained run of the table's env: recorded into
<out>/dataset), or else the expert is trained first from the table's tuned RL preset into <out>/expert
(Table 5: cartpole_seed_ppo for 100k frames; Table 8: thesis_ballbalance_ppo_tuned for 30 s; Table 10
needs --expert or --dataset: its SAC expert takes ~40 min). Their rows add the run's reward as a share
of the dataset's average (summary.json's "demonstrations": best training window over the dataset's
average 1000-step window; with --eval-every, also the best greedy evaluation over its average episode).

Then a learning-curve plot like the thesis's Figures 14-22: reward per window against training
seconds, one line per algorithm (mean over seeds, min-max shaded), the thesis's max marked with a
star at its time to max. Everything lands in --out (default: a fresh folder under bench/):
    <out>/<algo>/seed<k>/   each run's folder (config.yaml, summary.json, metrics.csv, updates.csv;
                            checkpoints removed unless --keep-checkpoints)
    <out>/expert/           the trained expert (imitation rows without --expert or --dataset)
    <out>/dataset/          its mode=record run folder; the demonstrations in <out>/dataset/dataset/
    <out>/table.md          the printed table
    <out>/results.json      the per-seed summaries and the medians
    <out>/table<T>.png      the curves
With --stop-at-max each run ends as soon as one of its training windows reaches the thesis's max reward of
its row (train.stop_at_window=MAX), so the seeds that get there early do not spend the rest of the budget;
their frames, seconds and mean step then cover the run up to that window's batch.
Running again with the same --out reuses the runs that finished (their summary.json), so an
interrupted bench continues; the curves and table can be redrawn from the folders.

    .venv/bin/python scripts/bench_thesis.py --table 5                       # 4 algos x 5 seeds x 150 s
    .venv/bin/python scripts/bench_thesis.py --table 5 --tuned --seconds 30 --seeds 3
    .venv/bin/python scripts/bench_thesis.py --table 6 --tuned --algos ppo dqn --seeds 3 --seconds 600 --stop-at-max
    .venv/bin/python scripts/bench_thesis.py --table 8 --algos ddpg --seeds 1 --extra device=cuda
    .venv/bin/python scripts/bench_thesis.py --table 5 --tuned --algos gail gail_without_bc --seconds 20
    .venv/bin/python scripts/bench_thesis.py --table 10 --tuned --algos gail --dataset RECORD_RUN/dataset \
        --eval-every 10000
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
import time
from pathlib import Path
from typing import Iterator, Optional

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

PRESETS = ROOT / "conf" / "experiment"
TABLE_ENVS = {"5": "cartpole_seed", "6": "catch", "8": "ballbalance", "10": "halfcheetah", "11": "driving"}
IMITATION = {"gail", "gail_without_bc", "dagger", "bc"}  # imitation learning: rows that learn from a dataset
THESIS_INTERACTIONS = 100_000  # the thesis's datasets (Tables 4, 7, 9): 100k interactions of its expert
# our own demonstrator, trained when neither --dataset nor --expert is given: (preset, overrides)
EXPERTS = {
    "5": ("cartpole_seed_ppo", ["train.frames=100000"]),  # the README's seed-protocol CartPole expert
    "8": ("thesis_ballbalance_ppo_tuned", ["train.seconds=30"]),  # the tuned BallBalance preset, briefly
}
NO_EXPERT = {"10": "training its SAC expert (experiment=halfcheetah_sac) takes ~40 min here"}
FRAMES = 1_000_000_000  # frame budget of every run: never binds before the wall clock
TIE = 1e-9  # a window within this of the thesis's max counts as reaching it


def preset_name(env: str, algo: str, tuned: bool) -> str:
    return f"thesis_{env}_{algo}" + ("_tuned" if tuned else "")


def read_curve(run_dir: Path) -> list[tuple[int, float, float]]:
    """(frames, seconds, reward) of each closed training window (metrics.csv, read as unified-report reads it)."""
    from unified.report import read_curve as read_metrics

    return [
        (int(frames), seconds, reward)
        for frames, seconds, reward in read_metrics(Path(run_dir) / "metrics.csv").tolist()
    ]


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


def fail(message: str):
    """A user mistake: one line on stderr, exit status 2 (as unified-run)."""
    print(f"bench_thesis.py: error: {message}", file=sys.stderr, flush=True)
    raise SystemExit(2)


def expert_run_dir(path: Path) -> Path:
    """The run folder of `path`: a trained run folder or one of its checkpoints/ckpt_* folders."""
    from unified.loop import checkpoint as ckpt

    path = Path(path).expanduser()
    try:
        found = ckpt.find_checkpoint(path)
    except Exception as err:
        fail(str(err).replace("checkpoint.load=", "--expert ", 1))
    run = found.parent.parent
    if not (run / "config.yaml").is_file():
        fail(f"--expert {path}: no config.yaml in {run}; pass a run folder as unified-run wrote it")
    return run


def train_expert(table: str, out: Path) -> Path:
    """Our own demonstrator for `table`, trained from its tuned RL preset into <out>/expert (reused when finished)."""
    from unified.config.schemas import compose_config
    from unified.loop.launch import run_experiment

    preset, overrides = EXPERTS[table]
    run_dir = out / "expert"
    if (run_dir / "summary.json").is_file() and (run_dir / "checkpoints").is_dir():
        print(f"#   expert {preset} (reused): {run_dir}", file=sys.stderr, flush=True)
        return run_dir
    if run_dir.exists():
        shutil.rmtree(run_dir)  # an interrupted run: start it again
    cfg = compose_config(
        [
            f"experiment={preset}",
            "seed=0",
            "eval.every=0",
            "checkpoint.every=1000000000000",
            "progress=none",
            *overrides,
        ]
    )
    summary = run_experiment(cfg, run_dir)
    print(
        f"#   expert {preset}: max {fmt(summary['max_reward'], '.1f')} in {summary['frames']} frames, "
        f"{summary['seconds']:.1f} s: {run_dir}",
        file=sys.stderr,
        flush=True,
    )
    return run_dir


def record_dataset(checkpoint: Path, expert: Path, env: str, out: Path, frames: int) -> Path:
    """`frames` interactions of `checkpoint` (a run folder or checkpoint of the run `expert`; mode=record,
    seed 0, the run's own env, algo and network config) in <out>/dataset; an earlier recording of the
    same checkpoint and size there is reused."""
    from omegaconf import OmegaConf

    from unified.config.schemas import compose_config
    from unified.datasets import find_dataset
    from unified.loop.launch import run_experiment

    saved = OmegaConf.load(expert / "config.yaml")
    if saved.env.name != env:
        fail(
            f"--expert {expert} was trained on env={saved.env.name}, this table is on env={env}; "
            f"pass an expert of {env}"
        )
    run_dir = out / "dataset"
    if (run_dir / "dataset" / "dataset.json").is_file():
        info = json.loads((find_dataset(run_dir) / "dataset.json").read_text())
        recorded = OmegaConf.load(run_dir / "config.yaml").record.frames
        if Path(info.get("checkpoint", "")).resolve() != Path(checkpoint).resolve() or recorded != frames:
            fail(
                f"{run_dir} holds a dataset of another expert or size "
                f"({info.get('checkpoint')}, record.frames={recorded}); pass another --out"
            )
        print(f"#   dataset (reused): {run_dir / 'dataset'}", file=sys.stderr, flush=True)
        return run_dir / "dataset"
    if run_dir.exists():
        shutil.rmtree(run_dir)  # an interrupted recording
    try:
        cfg = compose_config(
            [
                f"env={saved.env.name}",
                f"algo={saved.algo.name}",
                f"network={saved.network.name}",
                "mode=record",
                f"checkpoint.load={checkpoint}",
                f"record.frames={frames}",
                "seed=0",
                "progress=none",
            ]
        )
        cfg = OmegaConf.merge(
            cfg, {"env": saved.env, "algo": saved.algo, "network": saved.network}
        )  # the expert's own values
    except Exception as err:  # a config.yaml of another version of unified, or damaged
        fail(
            f"--expert {checkpoint}: cannot rebuild its run's config from {expert / 'config.yaml'} "
            f"({type(err).__name__}); pass a run of this version of unified"
        )
    result = run_experiment(cfg, run_dir)
    print(result["table"], file=sys.stderr, flush=True)
    return run_dir / "dataset"


def demonstrations_for(args, table: str, env: str, out: Path):
    """The dataset the imitation rows learn from (--dataset, a recording of --expert, or of our own
    expert trained here), checked to be a dataset of the table's env."""
    from unified.datasets import load_dataset

    if args.dataset is not None and args.expert is not None:
        fail("pass --dataset PATH or --expert RUN_DIR, not both")
    if args.dataset is not None:
        path = args.dataset
    else:
        if args.expert is not None:
            checkpoint, expert = args.expert, expert_run_dir(args.expert)
        elif table in EXPERTS:
            checkpoint = expert = train_expert(table, out)
        else:
            fail(
                f"Table {table}'s imitation rows need demonstrations: pass --expert RUN_DIR (a trained run on {env}) "
                f"or --dataset PATH (a mode=record dataset); {NO_EXPERT.get(table, 'no expert preset for it')}"
            )
        path = record_dataset(checkpoint, expert, env, out, args.record_frames)
    demos = load_dataset(path, option="--dataset")
    if demos.info.get("env") != env:
        fail(
            f"--dataset {path} was recorded on env={demos.info.get('env')}, Table {table} is on env={env}; "
            f"pass a dataset of {env}"
        )
    stats = demos.stats or {}
    episodes, windows = stats.get("episodes", {}), stats.get("windows", {})
    print(
        f"#   demonstrations {demos.path}: {len(demos)} interactions"
        f"{'' if len(demos) == THESIS_INTERACTIONS else ' (the thesis: %d)' % THESIS_INTERACTIONS}, "
        f"{episodes.get('count')} complete episodes, average episode {fmt(episodes.get('average_reward'), '.1f')}, "
        f"average 1000-step window {fmt(windows.get('average_reward'), '.1f')}",
        file=sys.stderr,
        flush=True,
    )
    return demos


def run_one(
    preset: str, seed: int, budget: list[str], run_dir: Path, extra: list[str], eval_every: int, keep_checkpoints: bool
) -> tuple[dict, bool]:
    """Trains one seed of `preset` in `run_dir` (or reuses the finished run there); (summary, reused)."""
    from omegaconf import OmegaConf

    from unified.config.schemas import compose_config
    from unified.loop.launch import run_experiment
    from unified.report import read_summary

    overrides = [
        f"experiment={preset}",
        f"seed={seed}",
        f"eval.every={eval_every}",
        "checkpoint.every=1000000000000",
        "progress=none",
        *budget,
        *extra,
    ]
    cfg = compose_config(overrides)
    summary_path = run_dir / "summary.json"
    if summary_path.is_file():
        saved, now = (
            OmegaConf.load(run_dir / "config.yaml"),
            OmegaConf.create(OmegaConf.to_container(cfg, resolve=True)),
        )
        for c in (saved, now):
            c.pop("progress", None)
        if saved != now:
            raise SystemExit(f"{run_dir} holds a finished run of another config; pass another --out")
        return read_summary(run_dir), True
    if run_dir.exists():
        shutil.rmtree(run_dir)  # an interrupted run: start it again
    summary = run_experiment(cfg, run_dir)
    if not keep_checkpoints:
        shutil.rmtree(run_dir / "checkpoints", ignore_errors=True)  # replay buffers can be GBs
    return summary, False


def budget_overrides(args) -> list[str]:
    """--frames: a frame budget (no wall clock); otherwise the wall clock ends every run (--seconds, or the
    preset's thesis budget), with train.frames set so high that it never binds first."""
    if args.frames is not None:
        return [f"train.frames={args.frames}", "train.seconds=null"]
    return [f"train.frames={FRAMES}", *([f"train.seconds={args.seconds}"] if args.seconds is not None else [])]


def run_seeds(preset: str, seeds: int, args, algo_dir: Path, extra: list[str]) -> Iterator[tuple[dict, bool]]:
    """run_one for seeds 0..seeds-1, in seed order as each finishes; --jobs of them at once
    (separate processes: each its own torch)."""
    jobs = [
        (preset, seed, budget_overrides(args), algo_dir / f"seed{seed}", extra, args.eval_every, args.keep_checkpoints)
        for seed in range(seeds)
    ]
    if args.jobs == 1:
        yield from (run_one(*job) for job in jobs)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        yield from pool.map(run_one, *zip(*jobs))


def aggregate(runs: list[dict], thesis: dict) -> dict:
    """Medians over seeds, and the seeds reaching the thesis's max (from their curves)."""
    reached = [r["reached_thesis_max"] for r in runs if r["reached_thesis_max"] is not None]
    agg = {
        "seeds": len(runs),
        "max_reward": median([r["summary"]["max_reward"] for r in runs]),
        "steps_to_max_thousand": median(
            [None if r["summary"]["steps_to_max"] is None else r["summary"]["steps_to_max"] / 1000 for r in runs]
        ),
        "time_to_max_s": median([r["summary"]["time_to_max"] for r in runs]),
        "mean_step_ms": median([r["summary"]["mean_step_ms"] for r in runs]),
        "frames": median([r["summary"]["frames"] for r in runs]),
        "seeds_at_thesis_max": len(reached),
        "time_to_thesis_max_s": median([s for _, s in reached]),
        "steps_to_thesis_max_thousand": median([f / 1000 for f, _ in reached]),
    }
    ours = agg["time_to_thesis_max_s"]
    agg["speedup_vs_thesis"] = float(thesis["time_to_max_s"]) / ours if ours else None
    demos = [r["summary"].get("demonstrations") for r in runs]
    if any(demos):  # imitation: the run's rewards as shares of the dataset's averages
        for key in ("max_reward_share", "max_eval_episode_return_share", "last_eval_episode_return_share"):
            agg[key] = median([d.get(key) if d else None for d in demos])
    return agg


def share_text(agg: dict) -> str:
    """An IL row's best window (and best greedy evaluation) over the dataset's averages, in %."""
    if agg.get("max_reward_share") is None:
        return "-"
    text = f"{100 * agg['max_reward_share']:.1f}%"
    if agg.get("max_eval_episode_return_share") is not None:
        text += (
            f" / eval {100 * agg['max_eval_episode_return_share']:.1f}% "
            f"(last {100 * agg['last_eval_episode_return_share']:.1f}%)"
        )
    return text


def ratio_text(speedup: Optional[float]) -> str:
    if speedup is None:
        return "not reached"
    return f"{speedup:.1f}x faster" if speedup >= 1 else f"{1 / speedup:.1f}x slower"


def demonstrations_text(demos, env: str) -> str:
    """One line on the imitation rows' dataset, beside the thesis's (Tables 4, 7, 9)."""
    from unified.metrics.thesis import thesis_datasets

    stats = demos.stats or {}
    episodes, windows = stats.get("episodes", {}), stats.get("windows", {})
    text = (
        f"Demonstrations of the imitation rows: {demos.path} ({demos.info.get('demonstrator')} expert, "
        f"{len(demos)} interactions, {episodes.get('count')} complete episodes averaging "
        f"{fmt(episodes.get('average_reward'), '.1f')}, "
        f"1000-step windows averaging {fmt(windows.get('average_reward'), '.1f')})"
    )
    theirs = thesis_datasets().get(env)
    if theirs:
        text += (
            f"; the thesis's (Table {theirs['table']}, {theirs['demonstrator']}): "
            f"{theirs['interactions']} interactions, windows averaging {theirs['average_reward']}"
        )
    return text + "."


def format_rows(table: str, rows: list[dict], results: dict[str, dict], tuned: bool, demos=None, jobs: int = 1) -> str:
    env = TABLE_ENVS[table]
    kind = "ours (tuned presets, *_tuned)" if tuned else "the thesis's hyperparameters (thesis_* presets)"
    lines = [
        f"## Thesis Table {table} ({env}) rerun with {kind}: medians over seeds\n",
        "max reward = best 1000-step window; seeds at max = seeds whose best window reached the thesis's max; "
        "time to thesis max = median training seconds at which those seeds first did; "
        "vs thesis = the thesis's time to max over ours to the same reward; "
        "vs demonstrations (imitation rows) = max reward over the dataset's average 1000-step window "
        "(eval: the best greedy evaluation episode over the dataset's average episode return)."
        + (f" {jobs} seeds trained at once (--jobs {jobs}): they shared the machine." if jobs > 1 else "")
        + "\n",
        "| algorithm | seeds | max reward | seeds at thesis max | steps to max (k) | time to max (s) | mean step (ms) "
        "| time to thesis max (s) | thesis: max / steps (k) / time (s) / step (ms) | vs thesis | vs demonstrations |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        algo = row["algorithm"]
        theirs = (
            f"{row['max_reward']} / {row['steps_to_max_thousand']} / {row['time_to_max_s']} / {row['mean_step_ms']}"
        )
        res = results.get(algo)
        if res is None or "status" in res:
            status = "not built" if res is None else res["status"]
            lines.append(f"| {algo} | {status} | - | - | - | - | - | - | {theirs} | - | - |")
            continue
        a = res["aggregate"]
        lines.append(
            f"| {algo} | {a['seeds']} | {fmt(a['max_reward'], '.1f')} | {a['seeds_at_thesis_max']}/{a['seeds']} "
            f"| {fmt(a['steps_to_max_thousand'], '.1f')} | {fmt(a['time_to_max_s'], '.1f')} "
            f"| {fmt(a['mean_step_ms'], '.3f')} | {fmt(a['time_to_thesis_max_s'], '.1f')} | {theirs} "
            f"| {ratio_text(a['speedup_vs_thesis'])} | {share_text(a)} |"
        )
    if demos is not None:
        lines += ["", demonstrations_text(demos, env)]
    return "\n".join(lines)


def plot_curves(table: str, rows: list[dict], results: dict[str, dict], path: Path, tuned: bool) -> Path:
    """Reward per window against training seconds; mean over seeds, min-max shaded; thesis max starred.
    unified-report's figures' backend and colours (one per algorithm, in the table's order)."""
    import numpy as np

    from unified.report import algo_colors, pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5))
    built = [r for r in rows if r["algorithm"] in results and "status" not in results[r["algorithm"]]]
    colors = algo_colors([r["algorithm"] for r in built])
    for row in built:
        algo, color = row["algorithm"], colors[row["algorithm"]]
        curves = [np.array([(s, r) for _, s, r in run["curve"]]) for run in results[algo]["runs"] if run["curve"]]
        if curves:
            end = max(c[-1, 0] for c in curves)
            grid = np.linspace(0.0, end, 400)
            # each seed between its first and last window; NaN outside
            ys = np.stack(
                [
                    np.where((grid >= c[0, 0]) & (grid <= c[-1, 0]), np.interp(grid, c[:, 0], c[:, 1]), np.nan)
                    for c in curves
                ]
            )
            have = ~np.all(np.isnan(ys), axis=0)
            g, y = grid[have], ys[:, have]
            ax.plot(g, np.nanmean(y, axis=0), color=color, label=f"{algo} (ours, {len(curves)} seeds)")
            if len(curves) > 1:
                ax.fill_between(g, np.nanmin(y, axis=0), np.nanmax(y, axis=0), color=color, alpha=0.2, linewidth=0)
            if len(g) == 1:  # a single window: a line needs two points
                ax.scatter(g, np.nanmean(y, axis=0), color=color)
        ax.scatter(
            [float(row["time_to_max_s"])],
            [float(row["max_reward"])],
            marker="*",
            s=160,
            color=color,
            edgecolors="black",
            linewidths=0.5,
            zorder=5,
            label=f"{algo} thesis max at its time to max",
        )
    ax.set_xlabel("training time (s)")
    ax.set_ylabel("reward per 1000-step window")
    which = "tuned presets" if tuned else "thesis hyperparameters"
    ax.set_title(f"Thesis Table {table}: {TABLE_ENVS[table]}, {which}")
    ax.grid(alpha=0.3)
    if built:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: Optional[list[str]] = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--table", required=True, choices=sorted(TABLE_ENVS, key=int))
    parser.add_argument(
        "--seconds", type=float, default=None, help="training budget per run (default: the thesis's, from the preset)"
    )
    parser.add_argument(
        "--frames",
        type=int,
        default=None,
        help="frame budget per run instead of a wall-clock one (results then do not depend on the machine's load)",
    )
    parser.add_argument("--seeds", type=int, default=None, help="seeds per algorithm (default: 5 for table 5, else 3)")
    parser.add_argument(
        "--tuned", action="store_true", help="our presets (thesis_<env>_<algo>_tuned) instead of the thesis's"
    )
    parser.add_argument(
        "--algos", nargs="+", default=None, help="only these rows of the table (e.g. ppo dqn reinforce_lstm)"
    )
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: a fresh one under bench/)")
    parser.add_argument("--extra", nargs="*", default=[], help="more overrides for every run, e.g. device=cuda")
    parser.add_argument(
        "--eval-every", type=int, default=0, help="eval.every for every run (default 0: no evaluations)"
    )
    parser.add_argument(
        "--stop-at-max",
        action="store_true",
        help="end each run once a training window reaches the thesis's max reward of its row "
        "(train.stop_at_window); the wall-clock budget still caps the runs that never do",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="seeds of a row trained at once, one process each (default 1; runs use threads=1, so up to one "
        "per core: the runs then share the memory bus, and the table says so)",
    )
    parser.add_argument(
        "--keep-checkpoints", action="store_true", help="keep each run's final checkpoint (and replay buffer)"
    )
    parser.add_argument(
        "--dataset",
        type=Path,
        default=None,
        help="imitation rows: the demonstrations (a mode=record dataset folder, or its run folder)",
    )
    parser.add_argument(
        "--expert",
        type=Path,
        default=None,
        help="imitation rows: a trained run (or checkpoint) of the table's env to record the demonstrations from",
    )
    parser.add_argument(
        "--record-frames",
        type=int,
        default=THESIS_INTERACTIONS,
        help=f"interactions recorded from the expert (default {THESIS_INTERACTIONS}, the thesis's datasets)",
    )
    args = parser.parse_args(argv)
    from unified.common.errors import UserError

    try:
        return run_bench(parser, args)
    except UserError as err:  # a bad preset value, a dataset that does not fit the env, ...
        fail(str(err))


def run_bench(parser: argparse.ArgumentParser, args) -> dict:
    from unified.metrics.thesis import result_rows

    table, env = args.table, TABLE_ENVS[args.table]
    seeds = args.seeds if args.seeds is not None else (5 if table == "5" else 3)
    rows = result_rows(table)
    if args.algos:
        unknown = set(args.algos) - {r["algorithm"] for r in rows}
        if unknown:
            parser.error(
                f"--algos {sorted(unknown)}: not in Table {table} (its rows: {[r['algorithm'] for r in rows]})"
            )
        rows = [r for r in rows if r["algorithm"] in args.algos]
    out = (
        args.out
        or ROOT / "bench" / f"thesis_table{table}{'_tuned' if args.tuned else ''}_{time.strftime('%Y%m%d-%H%M%S')}"
    )
    if args.frames is not None and (args.frames <= 0 or args.seconds is not None):
        fail(f"--frames {args.frames} must be positive and comes instead of --seconds; pass one of them")
    if args.record_frames <= 0:
        fail(f"--record-frames {args.record_frames} must be positive")
    if args.jobs < 1:
        fail(f"--jobs {args.jobs} must be at least 1")
    out.mkdir(parents=True, exist_ok=True)

    # the imitation rows' dataset first: a bad --dataset or --expert fails before any training
    demos = None
    if any(
        r["algorithm"] in IMITATION and (PRESETS / f"{preset_name(env, r['algorithm'], args.tuned)}.yaml").is_file()
        for r in rows
    ):
        demos = demonstrations_for(args, table, env, out)

    results: dict[str, dict] = {}
    for row in rows:
        algo = row["algorithm"]
        preset = preset_name(env, algo, args.tuned)
        if not (PRESETS / f"{preset}.yaml").is_file():
            results[algo] = {"status": f"no preset {preset}"}
            continue
        extra = [
            *([f"algo.dataset={demos.path.resolve()}"] if algo in IMITATION else []),
            *([f"train.stop_at_window={float(row['max_reward'])}"] if args.stop_at_max else []),
            *args.extra,
        ]
        runs = []
        for seed, (summary, reused) in enumerate(run_seeds(preset, seeds, args, out / algo, extra)):
            run_dir = out / algo / f"seed{seed}"
            curve = read_curve(run_dir)
            reached = first_reaching(curve, float(row["max_reward"]))
            runs.append(
                {
                    "seed": seed,
                    "run_dir": str(run_dir),
                    "summary": summary,
                    "curve": curve,
                    "reached_thesis_max": reached,
                }
            )
            vs_demos = (
                "; vs demonstrations " + share_text(summary["demonstrations"]) if "demonstrations" in summary else ""
            )
            print(
                f"#   {preset} seed {seed}{' (reused)' if reused else ''}: max {fmt(summary['max_reward'], '.1f')} at "
                f"{summary['steps_to_max']} frames, {fmt(summary['time_to_max'], '.1f')} s; "
                f"{summary['frames']} frames in "
                f"{summary['seconds']:.1f} s, {fmt(summary['mean_step_ms'], '.3f')} ms/step; thesis max "
                f"{row['max_reward']} {'reached at %.1f s' % reached[1] if reached else 'not reached'}{vs_demos}",
                file=sys.stderr,
                flush=True,
            )
        results[algo] = {"preset": preset, "runs": runs, "aggregate": aggregate(runs, row)}
        if algo in IMITATION:
            a = results[algo]["aggregate"]
            print(
                f"#   {algo}: median best window {fmt(a['max_reward'], '.1f')} = {share_text(a)} of the demonstrations",
                file=sys.stderr,
                flush=True,
            )

    text = format_rows(table, rows, results, args.tuned, demos, args.jobs)
    print(text, flush=True)
    (out / "table.md").write_text(text + "\n")
    demonstrations = (
        None
        if demos is None
        else {
            "dataset": str(demos.path),
            "info": {k: v for k, v in demos.info.items() if k != "fields"},
            "stats": demos.stats,
        }
    )
    (out / "results.json").write_text(
        json.dumps(
            {
                "table": table,
                "env": env,
                "tuned": args.tuned,
                "seconds": args.seconds,
                "frames": args.frames,
                "seeds": seeds,
                "stop_at_max": args.stop_at_max,
                "thesis": rows,
                "demonstrations": demonstrations,
                "results": results,
            },
            indent=1,
            default=str,
        )
    )
    png = plot_curves(table, rows, results, out / f"table{table}.png", args.tuned)
    print(f"\nlearning curves: {png}\nrun folders, table.md, results.json: {out}", flush=True)
    return results


if __name__ == "__main__":
    main()
