"""The report's figures (matplotlib, Agg): learning curves per env, rliable's aggregate interval
estimates and performance profile, one colour per algorithm throughout."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from unified.report.runs import Run
from unified.report.statistics import AGGREGATES, AXES, Aggregates, mean_curve


def algo_colors(algos: list[str]) -> dict[str, tuple]:
    """One tab10 colour per algorithm, in the order given."""
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    return {algo: cmap(i % 10) for i, algo in enumerate(algos)}


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only, no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_curves(
    groups: dict[tuple[str, str], list[Run]], axis: str, path: Path, colors: dict, reps: int, seed: int
) -> None:
    """The thesis's figure: reward per window against training seconds (or frames), one line per
    algorithm (mean over seeds, shaded 95% bootstrap CI), one subplot per env."""
    plt = pyplot()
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
                ax.plot(
                    r.curve[:, col],
                    r.curve[:, 2],
                    color=color,
                    alpha=0.25 if curve is not None else 0.9,
                    linewidth=0.8,
                    marker="." if len(r.curve) < 20 else None,
                )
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
                    ax.plot(
                        r.curve[:, col],
                        r.curve[:, 2],
                        color=color,
                        linestyle="--",
                        linewidth=1.2,
                        label=f"{algo} seed {r.seed}: partial",
                    )
        unit = f"{windows.pop()} interactions" if len(windows) == 1 and None not in windows else "window"
        ax.set_title(env)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"reward per {unit}")
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8)
    for ax in list(axes.flat)[len(envs) :]:
        ax.set_visible(False)
    fig.suptitle(
        f"Reward per window against {xlabel}\nmean over seeds; shaded: its 95% bootstrap CI; faint: each seed; "
        "dashed: partial runs",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_success(groups: dict[tuple[str, str], list[Run]], path: Path, colors: dict) -> None:
    """Goal envs: the evaluations' success rate against frames, one line per algorithm (the mean over seeds where
    they were evaluated at the same frames), each seed faint; one subplot per env that reports success."""
    plt = pyplot()
    envs = sorted({env for (env, _), runs in groups.items() if any(len(r.success) for r in runs)})
    ncols = min(3, len(envs))
    nrows = math.ceil(len(envs) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(6.0 * ncols, 4.2 * nrows), squeeze=False)
    for ax, env in zip(axes.flat, envs):
        for (g_env, algo), runs in sorted(groups.items()):
            curves = [r.success for r in runs if g_env == env and len(r.success)]
            for curve in curves:
                ax.plot(curve[:, 0], curve[:, 1], color=colors[algo], alpha=0.3, linewidth=0.8, marker=".")
            if curves and all(np.array_equal(c[:, 0], curves[0][:, 0]) for c in curves):
                mean = np.mean([c[:, 1] for c in curves], axis=0)
                label = f"{algo} (mean of {len(curves)} seed{'s' if len(curves) != 1 else ''})"
                ax.plot(curves[0][:, 0], mean, color=colors[algo], linewidth=2.0, label=label)
        ax.set_title(env)
        ax.set_xlabel(AXES["frames"][1])
        ax.set_ylabel("eval success rate")
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=8)
    for ax in list(axes.flat)[len(envs) :]:
        ax.set_visible(False)
    fig.suptitle("Success rate of each evaluation against frames (eval.csv); faint: each seed", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_profile(agg: Aggregates, path: Path, colors: dict) -> None:
    from rliable import plot_utils

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    plot_utils.plot_performance_profiles(
        agg.profiles,
        agg.taus,
        performance_profile_cis=agg.profile_cis,
        ax=ax,
        colors={a: colors[a] for a in agg.profiles},
        xlabel=r"normalised score ($\tau$)",
        ylabel=r"fraction of runs with score > $\tau$",
    )
    ax.legend(fontsize=9)
    ax.set_title(f"Performance profile ({agg.score} window reward, normalised per env; shaded: 95% CI)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_aggregates(agg: Aggregates, path: Path, colors: dict) -> None:
    from rliable import plot_utils

    plt = pyplot()
    algos = list(agg.matrices)
    fig, _ = plot_utils.plot_interval_estimates(
        agg.point,
        {a: agg.interval[a] for a in algos},
        metric_names=[a.upper() if a == "iqm" else a.capitalize() for a in AGGREGATES],
        algorithms=algos,
        colors={a: colors[a] for a in algos},
        xlabel="normalised score",
        subfigure_width=3.6,
        row_height=0.5,
        xlabel_y_coordinate=-0.5 / max(1, len(algos)) - 0.1,
    )
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
