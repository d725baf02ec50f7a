"""`unified-report` on run folders written by hand with known numbers: 2 algorithms x 2 envs x 3 seeds
in two sweeps, one partial run (killed: metrics.csv rows, no summary.json) and one missing run
(config.yaml only). Nothing trains here."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from rerun.chunk import RrdReader
from rliable import library, metrics

from unified.report import main

UNIFIED_REPORT = str(Path(sys.executable).parent / "unified-report")
REPS, SEED = 300, 0
ENVS, ALGOS, SEEDS = ("cartpole_seed", "pendulum"), ("dqn", "ppo"), (0, 1, 2)
WINDOWS = 30
PNG = b"\x89PNG\r\n\x1a\n"


def known_summary(env: str, algo: str, seed: int) -> dict:
    """The numbers each fixture run reports: distinct per env, algorithm and seed."""
    e, a = ENVS.index(env), ALGOS.index(algo)
    top = 750.0 if env == "cartpole_seed" else -200.0
    return {
        "max_reward": top - 40.0 * a - 25.0 * seed - 10.0 * e * seed,
        "steps_to_max": 1000 * (10 + 3 * seed + 5 * a),
        "time_to_max": 2.5 + seed + 4.0 * a + e,
        "mean_step_ms": 0.2 + 0.05 * seed + 0.1 * a,
        "frames": WINDOWS * 1000,
        "seconds": 12.0 + seed + 3 * a,
    }


def write_run(
    folder: Path, env: str, algo: str, seed: int, windows: int = WINDOWS, summary: bool = True, rows: bool = True
) -> dict:
    """A run folder as unified-run writes it: config.yaml, metrics.csv, summary.json."""
    folder.mkdir(parents=True)
    s = known_summary(env, algo, seed)
    config = {
        "env": {"name": env, "num_envs": 1},
        "algo": {"name": algo, "lr": 0.001},
        "network": {"name": "mlp"},
        "metrics": {"name": "thesis", "window": 1000},
        "train": {"frames": WINDOWS * 1000},
        "seed": seed,
        "device": "cpu",
        "progress": "none",
    }
    (folder / "config.yaml").write_text(yaml.safe_dump(config))
    if rows:
        step = s["seconds"] / windows
        with open(folder / "metrics.csv", "w") as fh:
            fh.write("window,frames,seconds,reward\n")
            for k in range(1, windows + 1):
                reward = s["max_reward"] * min(1.0, k / 10) - (0 if k < 10 else 5.0 * (k % 3))
                fh.write(f"{k},{k * 1000},{k * step:.4f},{reward}\n")
    if summary:
        full = {
            "env": env,
            "algo": algo,
            "network": "mlp",
            "seed": seed,
            "episodes": 100,
            "windows": windows,
            **s,
            "eval": {
                "max_reward": s["max_reward"],
                "steps_to_max": 1000,
                "time_to_max": 1.0,
                "last_reward": 1.0,
                "last_episode_return": None,
                "max_episode_return": 1.0,
                "evaluations": 3,
            },
            "target_return": {"target": None, "train": None, "eval": None},
        }
        (folder / "summary.json").write_text(json.dumps(full))
    return s


def make_fixture(root: Path) -> tuple[Path, Path]:
    """Two sweeps (one per algorithm), as unified-run -m writes them, plus a partial and a missing run."""
    sweeps = root / "multirun" / "2026-01-01" / "10-00-00", root / "multirun" / "2026-01-02" / "11-00-00"
    for sweep, algo in zip(sweeps, ALGOS):
        for env in ENVS:
            for seed in SEEDS:
                write_run(sweep / f"algo={algo},env={env},seed={seed}", env, algo, seed)
        (sweep / "multirun.yaml").write_text("hydra: {}\n")
    write_run(sweeps[1] / "algo=ppo,env=cartpole_seed,seed=3", "cartpole_seed", "ppo", 3, windows=8, summary=False)
    write_run(sweeps[0] / "algo=dqn,env=pendulum,seed=7", "pendulum", "dqn", 7, summary=False, rows=False)
    return sweeps


def run_main(*args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(list(args))
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    sweeps = make_fixture(root)
    code, out, err = run_main(
        *map(str, sweeps), "--out", str(root / "report"), "--rerun", "--reps", str(REPS), "--seed", str(SEED)
    )
    assert code == 0, err
    return {"root": root, "dir": root / "report", "sweeps": sweeps, "stdout": out, "stderr": err}


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_figures_are_png_images(report):
    for name in ("curves_time.png", "curves_frames.png", "profile.png", "aggregates.png"):
        data = (report["dir"] / name).read_bytes()
        assert data[:8] == PNG, name
        assert len(data) > 10_000, (name, len(data))


def test_table_holds_the_mean_over_seeds_of_each_summary(report):
    rows = {(r["env"], r["algo"]): r for r in read_csv(report["dir"] / "table.csv")}
    assert set(rows) == {(e, a) for e in ENVS for a in ALGOS}
    for (env, algo), row in rows.items():
        assert int(row["seeds"]) == 3 and row["seed_list"] == "0 1 2"
        for key, column, scale in (
            ("max_reward", "max_reward", 1),
            ("steps_to_max", "steps_to_max_k", 1e-3),
            ("time_to_max", "time_to_max_s", 1),
            ("mean_step_ms", "mean_step_ms", 1),
        ):
            by_hand = sum(known_summary(env, algo, s)[key] * scale for s in SEEDS) / 3
            values = [known_summary(env, algo, s)[key] * scale for s in SEEDS]
            assert float(row[column]) == pytest.approx(by_hand), (env, algo, key)
            assert (
                min(values) - 1e-9
                <= float(row[f"{column}_low"])
                <= by_hand
                <= float(row[f"{column}_high"])
                <= max(values) + 1e-9
            )
    assert rows[("cartpole_seed", "ppo")]["partial_runs"] == "1"  # the killed seed 3 is not in the mean
    assert rows[("cartpole_seed", "ppo")]["thesis_max_reward"] == "750"  # thesis Table 5 beside ours
    assert rows[("pendulum", "ppo")]["thesis_table"] == ""
    md = (report["dir"] / "table.md").read_text()
    assert "| cartpole_seed | ppo (thesis, Table 5) |" in md
    assert (
        f"| cartpole_seed | dqn | 3 | "
        f"{sum(known_summary('cartpole_seed', 'dqn', s)['max_reward'] for s in SEEDS) / 3:.1f} [" in md
    )


def normalised_matrices() -> dict[str, np.ndarray]:
    """By hand: cartpole_seed over the thesis's best max reward on it (750, Table 5); pendulum,
    which the thesis lacks, min-max over all its complete runs. Rows: seeds 0-2; columns: envs sorted."""
    pendulum = [known_summary("pendulum", a, s)["max_reward"] for a in ALGOS for s in SEEDS]
    lo, hi = min(pendulum), max(pendulum)
    return {
        algo: np.array(
            [
                [
                    known_summary("cartpole_seed", algo, s)["max_reward"] / 750.0,
                    (known_summary("pendulum", algo, s)["max_reward"] - lo) / (hi - lo),
                ]
                for s in SEEDS
            ]
        )
        for algo in ALGOS
    }


def test_aggregates_are_rliables_on_the_normalised_scores(report):
    matrices = normalised_matrices()
    np.random.seed(SEED)  # rliable 1.2 resamples with numpy's global RNG
    point, interval = library.get_interval_estimates(
        matrices, lambda x: np.array([metrics.aggregate_iqm(x)]), reps=REPS
    )
    rows = {r["algo"]: r for r in read_csv(report["dir"] / "aggregates.csv")}
    assert set(rows) == set(ALGOS)
    for algo in ALGOS:
        assert float(rows[algo]["iqm"]) == pytest.approx(point[algo][0])
        assert float(rows[algo]["iqm_low"]) == pytest.approx(interval[algo][0, 0])
        assert float(rows[algo]["iqm_high"]) == pytest.approx(interval[algo][1, 0])
        assert float(rows[algo]["mean"]) == pytest.approx(matrices[algo].mean())
        assert rows[algo]["envs"] == "cartpole_seed pendulum" and rows[algo]["runs_per_env"] == "3"
    agg = report_aggregates(report)
    np.random.seed(SEED)
    profiles, cis = library.create_performance_profile(matrices, agg.taus, reps=REPS)
    for algo in ALGOS:
        np.testing.assert_allclose(agg.profiles[algo], profiles[algo])
        np.testing.assert_allclose(agg.profile_cis[algo], cis[algo])
    scores = read_csv(report["dir"] / "scores.csv")
    assert {r["normalisation"] for r in scores if r["env"] == "pendulum"} == {"min-max across runs"}
    assert {r["normalisation"] for r in scores if r["env"] == "cartpole_seed"} == {"thesis Table 5 max (dqn)"}


def report_aggregates(report):
    from unified.report import aggregates, load_runs

    return aggregates(load_runs(list(report["sweeps"])), "max", REPS, SEED)


def test_partial_and_missing_runs_are_named(report):
    md = (report["dir"] / "report.md").read_text()
    page = (report["dir"] / "report.html").read_text()
    section = md.split("## Missing or partial runs")[1].split("\n## ")[0]
    assert "algo=ppo,env=cartpole_seed,seed=3" in section and "no summary.json" in section and "8 windows" in section
    assert "algo=dqn,env=pendulum,seed=7" in section and "never closed a window" in section
    assert "<h2>Missing or partial runs</h2>" in page
    assert "algo=ppo,env=cartpole_seed,seed=3" in page.split("<h2>Missing or partial runs</h2>")[1]
    lines = [ln for ln in report["stderr"].splitlines() if "missing or partial run" in ln]
    assert len(lines) == 2 and any("seed=3" in ln for ln in lines)
    assert "| cartpole_seed | ppo | 3 (+1 incomplete) |" in md


def test_html_embeds_every_image(report):
    page = (report["dir"] / "report.html").read_text()
    assert page.count('src="data:image/png;base64,') == 4
    assert '.png"' not in page  # nothing links to a file beside it
    import base64

    first = page.split('src="data:image/png;base64,')[1].split('"')[0]
    assert base64.b64decode(first)[:8] == PNG
    assert "<table>" in page and "cartpole_seed" in page


def test_rerun_recording_holds_each_runs_curve(report):
    reader = RrdReader(report["dir"] / "report.rrd")
    rows, timelines = Counter(), {}
    for chunk in reader.stream().collect().stream():
        rows[str(chunk.entity_path)] += chunk.num_rows
        timelines[str(chunk.entity_path)] = set(chunk.timeline_names)
    expected = {f"/reward/{e}/{a}/seed_{s}": WINDOWS for e in ENVS for a in ALGOS for s in SEEDS}
    expected["/reward/cartpole_seed/ppo/seed_3"] = 8  # the partial run's windows
    assert {k: v for k, v in rows.items() if k.startswith("/reward/")} == expected
    for entity in expected:
        assert {"frames", "train_time"} <= timelines[entity]


def test_aggregates_keep_as_many_seeds_on_each_env(tmp_path):
    from unified.report import aggregates, load_runs

    for env in ENVS:
        for seed in SEEDS if env == "pendulum" else SEEDS[:2]:
            write_run(tmp_path / f"{env}_{seed}", env, "ppo", seed)
    agg = aggregates(load_runs([tmp_path]), "max", 50, SEED)
    assert agg.matrices["ppo"].shape == (2, 2) and agg.envs["ppo"] == list(ENVS)
    assert [(r.env, r.seed) for r in agg.dropped] == [("pendulum", 2)]


def test_a_single_run_folder_is_a_report(tmp_path):
    write_run(tmp_path / "outputs" / "2026-01-01" / "10-00-00_pendulum_ppo", "pendulum", "ppo", 0)
    code, out, err = run_main(
        str(tmp_path / "outputs" / "2026-01-01" / "10-00-00_pendulum_ppo"), "--out", str(tmp_path / "r"), "--reps", "50"
    )
    assert code == 0, err
    assert (
        "(1 runs)" in out
        and (tmp_path / "r" / "report.html").is_file()
        and not (tmp_path / "r" / "report.rrd").exists()
    )
    (row,) = read_csv(tmp_path / "r" / "table.csv")
    assert float(row["max_reward"]) == known_summary("pendulum", "ppo", 0)["max_reward"]


def one_line_error(args: list[str]) -> str:
    code, out, err = run_main(*args)
    assert code == 2, (out, err)
    assert err.count("\n") == 1 and err.startswith("unified-report: error: ") and "Traceback" not in err, err
    return err


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    assert "no such folder" in one_line_error([str(tmp_path / "nowhere"), "--out", str(tmp_path / "r")])
    (tmp_path / "empty").mkdir()
    assert "no run folders" in one_line_error([str(tmp_path / "empty"), "--out", str(tmp_path / "r")])
    write_run(tmp_path / "sweep" / "a", "pendulum", "ppo", 0)
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "report.md").write_text("an earlier report\n")
    err = one_line_error([str(tmp_path / "sweep"), "--out", str(tmp_path / "taken")])
    assert "not empty" in err and (tmp_path / "taken" / "report.md").read_text() == "an earlier report\n"
    (tmp_path / "sweep" / "a" / "summary.json").write_text("{not json")
    assert "summary.json" in one_line_error([str(tmp_path / "sweep"), "--out", str(tmp_path / "r")])
    assert not (tmp_path / "r").exists()  # nothing written for bad input


def test_console_script_reports_a_mistake_in_one_line(tmp_path):
    result = subprocess.run(
        [UNIFIED_REPORT, str(tmp_path / "nowhere")], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "no such folder" in result.stderr and "Traceback" not in result.stderr
