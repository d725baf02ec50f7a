"""`unified-report DIR... [--out REPORT_DIR] [--rerun]`: the thesis's figures and tables (chapter 4,
Figures 14-22, Tables 5-11) and rliable's aggregates, built from finished run folders.

It reads what runs wrote (config.yaml, metrics.csv, summary.json) and never imports the CLI or
touches a run folder. docs/reports.md says what each output file holds and how its intervals and
normalisation are defined. Every interval is a 95% percentile stratified-bootstrap confidence
interval from rliable (`library.get_interval_estimates`, seeded with `--seed`).

Modules: runs (reading run folders), statistics (intervals, the results table's numbers,
normalised aggregates), plots (the figures), render (the report's files: Markdown, HTML, CSV,
Rerun; `build_report`), cli (`main`, the console script).
"""

from unified.report.cli import main
from unified.report.plots import algo_colors, plot_aggregates, plot_curves, plot_profile, pyplot
from unified.report.render import (
    Report,
    aggregate_cells,
    build_report,
    html_table,
    md_table,
    problem_lines,
    table_cells,
    write_aggregates_csv,
    write_rerun,
    write_scores_csv,
    write_table_csv,
)
from unified.report.runs import (
    Run,
    env_label,
    find_run_dirs,
    group_runs,
    load_run,
    load_runs,
    pooled_differences,
    read_curve,
    read_summary,
)
from unified.report.statistics import (
    AGGREGATES,
    CI,
    Aggregates,
    Normalisation,
    aggregate_func,
    aggregates,
    interval_estimates,
    mean_and_ci,
    mean_curve,
    normalisations,
    normalise,
    run_score,
    seeded,
    table_rows,
)

__all__ = [
    "main",
    "build_report",
    "Report",
    "Run",
    "env_label",
    "find_run_dirs",
    "read_curve",
    "read_summary",
    "load_run",
    "load_runs",
    "group_runs",
    "pooled_differences",
    "CI",
    "AGGREGATES",
    "seeded",
    "interval_estimates",
    "aggregate_func",
    "mean_and_ci",
    "mean_curve",
    "table_rows",
    "Normalisation",
    "normalisations",
    "run_score",
    "normalise",
    "Aggregates",
    "aggregates",
    "algo_colors",
    "pyplot",
    "plot_curves",
    "plot_profile",
    "plot_aggregates",
    "md_table",
    "html_table",
    "problem_lines",
    "table_cells",
    "write_table_csv",
    "aggregate_cells",
    "write_aggregates_csv",
    "write_scores_csv",
    "write_rerun",
]
