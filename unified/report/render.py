"""The report's files: the results table (Markdown, CSV), scores and aggregates (CSV), the
curves as a Rerun recording, report.md and report.html; `build_report` writes them all."""

from __future__ import annotations

import base64
import csv
import html
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Optional

import numpy as np

from unified.common.errors import UserError
from unified.report.plots import algo_colors, plot_aggregates, plot_curves, plot_profile, plot_success
from unified.report.runs import Run, group_runs, load_runs, pooled_differences
from unified.report.statistics import (
    AGGREGATES,
    SUCCESS_COLUMN,
    TABLE_COLUMNS,
    Aggregates,
    aggregates,
    normalise,
    run_score,
    table_rows,
)
from unified.report.trials import failed_trials

CSV_NAMES = {
    "max_reward": "max_reward",
    "steps_to_max": "steps_to_max_k",
    "time_to_max": "time_to_max_s",
    "mean_step_ms": "mean_step_ms",
}
THESIS_KEYS = {
    "max_reward": "max_reward",
    "steps_to_max": "steps_to_max_thousand",
    "time_to_max": "time_to_max_s",
    "mean_step_ms": "mean_step_ms",
}


def _cell(value: Optional[tuple], spec: str, seeds: int) -> str:
    if value is None:
        return "-"
    mean, low, high = value
    return format(mean, spec) if seeds < 2 else f"{mean:{spec}} [{low:{spec}}, {high:{spec}}]"


def table_cells(rows: list[dict]) -> tuple[list[str], list[list[str]]]:
    success = any("success_rate" in row for row in rows)  # goal envs: the eval success rate's column
    header = ["env", "algorithm", "seeds", *(title for _, title, _, _ in TABLE_COLUMNS)]
    header += [SUCCESS_COLUMN[1]] if success else []
    body = []
    for row in rows:
        seeds = f"{row['seeds']}" + (f" (+{row['partial']} incomplete)" if row["partial"] else "")
        body.append(
            [
                row["env"],
                row["algo"],
                seeds,
                *(_cell(row.get(key), spec, row["seeds"]) for key, _, _, spec in TABLE_COLUMNS),
                *([_cell(row.get("success_rate"), SUCCESS_COLUMN[3], row["seeds"])] if success else []),
            ]
        )
        if row["thesis"]:
            t = row["thesis"]
            body.append(
                [
                    row["env"],
                    f"{row['algo']} (thesis, Table {t['table']})",
                    "1",
                    *(str(t[THESIS_KEYS[key]]) for key, *_ in TABLE_COLUMNS),
                    *(["-"] if success else []),
                ]
            )
    return header, body


def write_table_csv(rows: list[dict], path: Path) -> None:
    fields = ["env", "algo", "seeds", "seed_list", "partial_runs"]
    for key, *_ in TABLE_COLUMNS:
        name = CSV_NAMES[key]
        fields += [name, f"{name}_low", f"{name}_high"]
    fields += ["thesis_table", *(f"thesis_{CSV_NAMES[key]}" for key, *_ in TABLE_COLUMNS)]
    if any("success_rate" in row for row in rows):  # goal envs: the final evaluation's success rate
        fields += ["success_rate", "success_rate_low", "success_rate_high"]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        for row in rows:
            out = {
                "env": row["env"],
                "algo": row["algo"],
                "seeds": row["seeds"],
                "seed_list": " ".join(map(str, row["seed_list"])),
                "partial_runs": row["partial"],
            }
            for key, *_ in TABLE_COLUMNS:
                name = CSV_NAMES[key]
                if key in row:
                    out[name], out[f"{name}_low"], out[f"{name}_high"] = (repr(v) for v in row[key])
            if "success_rate" in row:
                out["success_rate"], out["success_rate_low"], out["success_rate_high"] = map(repr, row["success_rate"])
            if row["thesis"]:
                out["thesis_table"] = row["thesis"]["table"]
                for key, *_ in TABLE_COLUMNS:
                    out[f"thesis_{CSV_NAMES[key]}"] = row["thesis"][THESIS_KEYS[key]]
            writer.writerow(out)


def aggregate_cells(agg: Aggregates) -> tuple[list[str], list[list[str]]]:
    header = ["algorithm", "envs", "runs per env", "IQM [95% CI]", "median [95% CI]", "mean [95% CI]"]
    body = []
    for algo, matrix in agg.matrices.items():
        cells = []
        for i, name in enumerate(AGGREGATES):
            p, (lo, hi) = agg.point[algo][i], agg.interval[algo][:, i]
            cells.append((name, f"{p:.3f} [{lo:.3f}, {hi:.3f}]"))
        cells = dict(cells)
        body.append(
            [algo, ", ".join(agg.envs[algo]), str(matrix.shape[0]), cells["iqm"], cells["median"], cells["mean"]]
        )
    return header, body


def write_aggregates_csv(agg: Aggregates, path: Path) -> None:
    fields = ["algo", "score", "envs", "runs_per_env"] + [f"{a}{s}" for a in AGGREGATES for s in ("", "_low", "_high")]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        for algo, matrix in agg.matrices.items():
            row = {"algo": algo, "score": agg.score, "envs": " ".join(agg.envs[algo]), "runs_per_env": matrix.shape[0]}
            for i, name in enumerate(AGGREGATES):
                row[name] = repr(float(agg.point[algo][i]))
                row[f"{name}_low"], row[f"{name}_high"] = (repr(float(v)) for v in agg.interval[algo][:, i])
            writer.writerow(row)


def write_scores_csv(runs: list[Run], agg: Aggregates, path: Path) -> None:
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(
            [
                "env",
                "algo",
                "seed",
                "run",
                "score",
                "norm_low",
                "norm_high",
                "normalisation",
                "normalised",
                "in_aggregate",
            ]
        )
        for r in runs:
            if not r.complete:
                continue
            norm = agg.norms[r.env]
            value = run_score(r, agg.score)
            writer.writerow(
                [
                    r.env,
                    r.algo,
                    r.seed,
                    str(r.path),
                    repr(value),
                    repr(norm.low),
                    repr(norm.high),
                    norm.how,
                    repr(normalise(value, norm)),
                    id(r) in agg.used,
                ]
            )


def write_rerun(runs: list[Run], path: Path) -> None:
    """Each run's curve as rr.Scalars under /reward/ENV/ALGO/seed_N on the frames (sequence) and
    train_time (duration) timelines, as the rerun logger logs a live run."""
    import rerun as rr
    import rerun.blueprint as rrb

    envs = sorted({r.env for r in runs})
    blueprint = rrb.Blueprint(
        rrb.Grid(*(rrb.TimeSeriesView(origin=rr.new_entity_path(["reward", env]), name=env) for env in envs)),
        rrb.TimePanel(timeline="train_time"),
        collapse_panels=True,
    )
    rec = rr.RecordingStream("unified", recording_id="unified-report")
    rec.save(path, default_blueprint=blueprint)
    for run in runs:
        if not len(run.curve):
            continue
        entity = rr.new_entity_path(["reward", run.env, run.algo, run.entity])
        rec.send_columns(
            entity,
            indexes=[
                rr.TimeColumn("frames", sequence=run.curve[:, 0].astype(np.int64)),
                rr.TimeColumn("train_time", duration=run.curve[:, 1]),
            ],
            columns=rr.Scalars.columns(scalars=run.curve[:, 2]),
        )
    rec.flush()
    rec.disconnect()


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
    failed_trials: list[str] = field(default_factory=list)  # sweep trials that did not finish (their sweep.csv rows)


def build_report(
    dirs: list[Path], out: Path, rerun: bool = False, score: str = "max", reps: int = 2000, seed: int = 0
) -> Report:
    """Reads the runs under `dirs` and writes the report into `out` (a new or empty folder)."""
    if reps < 1:
        raise UserError(f"--reps {reps}: the bootstrap needs at least 1 replication (2000 is usual)")
    try:
        runs = load_runs([Path(d) for d in dirs])
    except UserError as err:
        failed = failed_trials([Path(d) for d in dirs]) if str(err).startswith("no run folders") else []
        if failed:  # a sweep whose every trial failed before it ran
            raise UserError(f"{err}; the sweeps there have {len(failed)} failed trials, e.g. {failed[0]}") from None
        raise
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UserError(f"report folder {out} already exists and is not empty; pass --out NEW_FOLDER or remove it")
    groups = group_runs(runs)
    colors = algo_colors(sorted({r.algo for r in runs}))
    notes = []
    for (env, algo), g_runs in sorted(groups.items()):
        for key, values in pooled_differences(g_runs).items():
            notes.append(f"{algo} on {env} pools runs that differ in {key}: {', '.join(values)}")
    agg = aggregates(runs, score, reps, seed)
    for r in agg.dropped:
        notes.append(
            f"{_display(r.path)} ({r.env}, {r.algo}, seed {r.seed}) is left out of the aggregates: "
            f"{r.algo} has fewer complete seeds on another env (rliable needs as many on each)"
        )

    out.mkdir(parents=True, exist_ok=True)
    files = {
        name: out / name
        for name in (
            "curves_time.png",
            "curves_frames.png",
            "table.md",
            "table.csv",
            "scores.csv",
            "aggregates.csv",
            "profile.png",
            "aggregates.png",
            "report.md",
            "report.html",
        )
    }
    plot_curves(groups, "seconds", files["curves_time.png"], colors, reps, seed)
    plot_curves(groups, "frames", files["curves_frames.png"], colors, reps, seed)
    if any(len(r.success) for r in runs):  # goal envs: their evaluations' success rate
        files["success_frames.png"] = out / "success_frames.png"
        plot_success(groups, files["success_frames.png"], colors)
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
    sections["failed_trials"] = failed = failed_trials([Path(d) for d in dirs])
    files["report.md"].write_text(_markdown(sections, files))
    files["report.html"].write_text(_html(sections, files))
    return Report(out=out, runs=runs, files=files, problems=problems, notes=notes, aggregates=agg, failed_trials=failed)


def _all_runs_table(runs: list[Run]) -> str:
    from unified.metrics.thesis import format_table

    summaries = [
        {
            **r.summary,
            "env": r.env,
            "algo": f"{r.algo} (seed {r.seed})",
            "eval": r.summary.get("eval") or {"max_reward": None},
        }
        for r in runs
        if r.complete
    ]
    return format_table(summaries) if summaries else ""


def _sections(runs, dirs, rows, table, agg, problems, notes, score, reps, seed) -> dict:
    complete = sum(r.complete for r in runs)
    intro = (
        f"{len(runs)} runs ({complete} complete, {len(runs) - complete} missing or partial) under "
        f"{', '.join(map(str, dirs))}; built {datetime.now():%Y-%m-%d %H:%M}. Intervals: 95% percentile stratified "
        f"bootstrap CIs across seeds (rliable, {reps} replications, seed {seed}). See docs/reports.md."
    )
    norm_body = [[n.env, n.how, f"{n.low:g}", f"{n.high:g}"] for n in agg.norms.values()]
    score_name = "max window reward (summary.json)" if score == "max" else "last closed window's reward (metrics.csv)"
    return {
        "intro": intro,
        "table": table,
        "agg": aggregate_cells(agg) if agg.matrices else None,
        "norm": (["env", "normalisation", "0 at", "1 at"], norm_body),
        "score": score_name,
        "problems": problems,
        "notes": notes,
        "all_runs": _all_runs_table(runs),
    }


def _markdown(s: dict, files: dict) -> str:
    parts = [
        "# unified report",
        "",
        s["intro"],
        "",
        "## Learning curves (thesis Figures 14-22)",
        "",
        "Reward per window, mean over seeds on a common grid; shaded: 95% bootstrap CI of the mean; faint: each seed; "
        "dashed: partial runs.",
        "",
        "![reward against training seconds](curves_time.png)",
        "",
        "![reward against frames](curves_frames.png)",
        "",
        *(["![success rate against frames](success_frames.png)", ""] if "success_frames.png" in files else []),
        "## Results table (thesis Tables 5-11)",
        "",
        "Mean [95% bootstrap CI] over each group's complete runs, from their summary.json; "
        "the thesis's row below ours.",
        "",
        md_table(*s["table"]),
        "",
    ]
    parts += ["## Aggregates across seeds and envs (rliable)", ""]
    if s["agg"]:
        parts += [
            f"Score: {s['score']}, normalised per env as below.",
            "",
            md_table(*s["agg"]),
            "",
            "![aggregate estimates](aggregates.png)",
            "",
            "![performance profile](profile.png)",
            "",
            md_table(*s["norm"]),
            "",
        ]
    else:
        parts += ["No complete run to aggregate.", ""]
    parts += ["## Missing or partial runs", ""]
    parts += [f"- {p}" for p in s["problems"]] or ["None."]
    parts += [""]
    if s.get("failed_trials"):
        parts += [
            "## Failed sweep trials",
            "",
            "From each sweep's sweep.csv; a trial refused before it ran has no run folder.",
            "",
        ]
        parts += [f"- {t}" for t in s["failed_trials"]] + [""]
    if s["notes"]:
        parts += ["## Notes", ""] + [f"- {n}" for n in s["notes"]] + [""]
    if s["all_runs"]:
        parts += ["## All complete runs", "", s["all_runs"], ""]
    if "report.rrd" in files:
        parts += ["Interactive curves: `rerun report.rrd`.", ""]
    return "\n".join(parts)


_CSS = (
    "body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}"
    "table{border-collapse:collapse;margin:1em 0;font-size:0.9em}"
    "th,td{border:1px solid #ccc;padding:4px 8px;text-align:left}"
    "th{background:#f3f3f3}img{max-width:100%;display:block;margin:1em 0}.problem{color:#a40000}"
)


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _html(s: dict, files: dict) -> str:
    esc = html.escape
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>unified report</title>"
        f"<style>{_CSS}</style></head><body>",
        "<h1>unified report</h1>",
        f"<p>{esc(s['intro'])}</p>",
        "<h2>Learning curves (thesis Figures 14-22)</h2>",
        "<p>Reward per window, mean over seeds on a common grid; shaded: 95% bootstrap CI of the mean; "
        "faint: each seed; dashed: partial runs.</p>",
        _img(files["curves_time.png"], "reward against training seconds"),
        _img(files["curves_frames.png"], "reward against frames"),
        *([_img(files["success_frames.png"], "success rate against frames")] if "success_frames.png" in files else []),
        "<h2>Results table (thesis Tables 5-11)</h2>",
        "<p>Mean [95% bootstrap CI] over each group's complete runs, from their summary.json; "
        "the thesis's row below ours.</p>",
        html_table(*s["table"]),
        "<h2>Aggregates across seeds and envs (rliable)</h2>",
    ]
    if s["agg"]:
        parts += [
            f"<p>Score: {esc(s['score'])}, normalised per env as below.</p>",
            html_table(*s["agg"]),
            _img(files["aggregates.png"], "aggregate estimates"),
            _img(files["profile.png"], "performance profile"),
            html_table(*s["norm"]),
        ]
    else:
        parts += ["<p>No complete run to aggregate.</p>"]
    parts += ["<h2>Missing or partial runs</h2>"]
    if s["problems"]:
        parts += ["<ul>"] + [f"<li class='problem'>{esc(p)}</li>" for p in s["problems"]] + ["</ul>"]
    else:
        parts += ["<p>None.</p>"]
    if s.get("failed_trials"):
        parts += (
            [
                "<h2>Failed sweep trials</h2>",
                "<p>From each sweep's sweep.csv; a trial refused before it ran has no run folder.</p>",
                "<ul>",
            ]
            + [f"<li class='problem'>{esc(t)}</li>" for t in s["failed_trials"]]
            + ["</ul>"]
        )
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
