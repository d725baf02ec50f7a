"""Sweeps (unified.sweeps, docs/sweeps.md): the objective a trial returns, multi-seed trials, sweep.csv, a sweep
continued after a kill, and the engines: Hydra's Optuna sweeper on sqlite, submitit's local executor, an
in-process Ray. The tests that run an engine are marked `scale`; each skips, saying why, when its engine is missing."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import pytest
import yaml

from unified import sweeps
from unified.common.errors import UserError

from conftest import compose_config, run_cli, run_main

TINY = [
    "train.frames=256",
    "metrics.window=16",
    "eval.every=128",
    "eval.steps=50",
    "checkpoint.every=128",
    "checkpoint.every_seconds=null",
    "progress=none",
]
OBJECTIVE = "objective=eval.max_reward"  # measured by every evaluation (an evaluation of 50 steps may end no episode)


class Killed(BaseException):
    """The process dies here: no handler, no final checkpoint (as tests/loop/test_resume.py)."""


def kill_at_finish(monkeypatch, n: int) -> None:
    """The n-th run to finish dies just before writing its summary.json (its last checkpoint is written)."""
    from unified.loop.experiment import Experiment

    finish, calls = Experiment.finish, [0]

    def dying(self):
        calls[0] += 1
        if calls[0] == n:
            raise Killed()
        return finish(self)

    monkeypatch.setattr(Experiment, "finish", dying)


def rows(sweep: Path) -> list[dict]:
    with open(sweep / "sweep.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def summaries(sweep: Path) -> list[Path]:
    return sorted(sweep.rglob("summary.json"))


def one_line(result) -> str:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    return lines[0]


# ---------------------------------------------------------------------------------------------- the objective
def test_the_objective_is_a_number_of_summary_json_or_one_line():
    summary = {
        "max_reward": 3.5,
        "time_to_max": 0.2,
        "eval": {"max_episode_return": -31.5, "last_reward": None},
        "env": "x",
        "solved": True,
    }
    assert sweeps.objective_value(summary, "max_reward") == 3.5
    assert sweeps.objective_value(summary, "eval.max_episode_return") == -31.5
    with pytest.raises(
        UserError, match=r"has no eval.nope; its numeric keys: max_reward, time_to_max, eval.max_episode_return"
    ):
        sweeps.objective_value(summary, "eval.nope")
    with pytest.raises(UserError, match="is null"):  # never scored as nan
        sweeps.objective_value(summary, "eval.last_reward")
    for key in ("env", "solved", "eval"):
        with pytest.raises(UserError, match="not a finite number"):
            sweeps.objective_value(summary, key)
    with pytest.raises(UserError, match="not a finite number"):
        sweeps.objective_value({"x": float("nan")}, "x")
    with pytest.raises(UserError, match="not a dotted key"):
        sweeps.check_objective("eval..max")


def test_a_trial_aggregates_its_seeds():
    assert sweeps.aggregate([1, 2, 9], "mean") == 4
    assert sweeps.aggregate([1, 2, 9], "median") == 2
    assert sweeps.aggregate([4, 1, 2, 3], "median") == 2.5
    assert sweeps.aggregate([100, 1, 2, 3, 4, 5, 6, -100], "iqm") == 3.5  # the middle half: 2, 3, 4, 5
    assert sweeps.aggregate([1, 3], "iqm") == 2


def test_sweep_csv_keeps_one_row_per_trial_folder(tmp_path):
    sweeps.record(tmp_path, {"job": 1, "folder": "b", "overrides": "seed=1", "status": "running"})
    sweeps.record(tmp_path, {"job": 0, "folder": "a", "overrides": "seed=0", "status": "failed", "error": "one line"})
    sweeps.record(tmp_path, {"job": 1, "folder": "b", "overrides": "seed=1", "status": "done", "objective": 2.0})
    got = rows(tmp_path)
    assert [(r["job"], r["folder"], r["status"], r["objective"], r["error"]) for r in got] == [
        ("0", "a", "failed", "", "one line"),
        ("1", "b", "done", "2.0", ""),
    ]


def test_a_relative_sweep_folder_on_a_worker_is_the_launch_folders(tmp_path, monkeypatch):
    worker, launch = tmp_path / "worker", tmp_path / "launch"
    (worker / "multi" / "seed=0").mkdir(parents=True)
    launch.mkdir()
    monkeypatch.chdir(worker)
    sweep, trial = sweeps._from_launch_folder(Path("multi"), worker / "multi" / "seed=0", launch)
    assert (sweep, trial) == (launch / "multi", launch / "multi" / "seed=0")
    assert not (worker / "multi").exists()  # the empty folders Hydra made in the worker's folder are gone


# ---------------------------------------------------------------------------------------------- bad values
@pytest.mark.parametrize(
    "args, expected",
    [
        (["trial.seeds=0"], "trial.seeds=0 must be in [1, 1000]"),
        (["trial.seeds=2"], "trial.seeds=2 runs several seeds per trial of a sweep: add -m"),
        (["objective_direction=up"], "objective_direction"),
        (["trial.aggregate=max"], "trial.aggregate"),
        (["objective=eval..max"], "objective=eval..max is not a dotted key of summary.json"),
    ],
)
def test_bad_sweep_values_are_one_line_and_exit_2(tmp_path, args, expected):
    result = run_main(*args, *TINY, cwd=tmp_path)
    assert result.returncode == 2
    assert expected in one_line(result)
    assert not list(tmp_path.rglob("config.yaml"))


def test_a_single_run_prints_its_objective(tmp_path):
    result = run_main(OBJECTIVE, *TINY, "hydra.run.dir=run", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    value = json.loads((tmp_path / "run" / "summary.json").read_text())["eval"]["max_reward"]
    assert f"objective eval.max_reward = {value:.6g}" in result.stdout


def test_a_missing_objective_fails_the_trial_in_one_line_after_its_first_seed(tmp_path):
    result = run_main(
        "-m", "seed=0", "trial.seeds=2", "objective=eval.no_such_key", *TINY, "hydra.sweep.dir=sweep", cwd=tmp_path
    )
    assert result.returncode == 2
    line = one_line(result)
    assert "trial #0" in line and "objective=eval.no_such_key" in line and "its numeric keys: " in line
    (row,) = rows(tmp_path / "sweep")
    assert row["status"] == "failed" and "eval.no_such_key" in row["error"] and row["objective"] == ""
    assert len(summaries(tmp_path / "sweep")) == 1  # the second seed never ran


def test_a_sweep_into_a_folder_of_other_files_is_refused(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    result = run_main("-m", "seed=0,1", *TINY, "hydra.sweep.dir=mine", cwd=tmp_path)
    assert result.returncode == 2 and "already holds other files" in one_line(result)
    assert sorted(p.name for p in (tmp_path / "mine").iterdir()) == ["notes.txt"]


# --------------------------------------------------------------------------------------------- grids: sweep.csv, resume
@pytest.mark.scale
def test_sweep_csv_lists_a_failing_trial_and_the_report_shows_it(tmp_path):
    result = run_main("-m", "algo.lr=0.001,-1", OBJECTIVE, *TINY, "hydra.sweep.dir=sweep", cwd=tmp_path)
    assert result.returncode == 2
    assert "trial #1 (algo.lr=-1" in one_line(result)
    good, bad = rows(tmp_path / "sweep")
    assert (
        good["status"] == "done"
        and float(good["objective"]) == float(good["values"])
        and "algo.lr=0.001" in good["overrides"]
    )
    assert (tmp_path / "sweep" / good["folder"] / "summary.json").is_file()
    assert (
        bad["status"] == "failed"
        and bad["error"].startswith("algo.lr=-1.0 must be positive")
        and bad["objective"] == ""
    )
    assert not (tmp_path / "sweep" / bad["folder"]).exists()  # a refused trial leaves no folder, only its row

    from unified.report.cli import main as report

    report([str(tmp_path / "sweep"), "--out", str(tmp_path / "report"), "--reps", "10"])
    text = (tmp_path / "report" / "report.md").read_text()
    assert "## Failed sweep trials" in text and "trial #1 (algo.lr=-1" in text and "must be positive" in text
    assert "must be positive" in (tmp_path / "report" / "report.html").read_text()


@pytest.mark.scale
def test_a_killed_sweep_continues_skipping_finished_runs_and_resuming_the_killed(tmp_path, monkeypatch):
    command = ["-m", "seed=0,10", "trial.seeds=2", OBJECTIVE, *TINY, "hydra.sweep.dir=sweep"]
    with monkeypatch.context() as m:
        kill_at_finish(m, 3)  # trial #1's first seed (seed 10) dies after its last checkpoint
        with pytest.raises(Killed):
            run_main(*command, cwd=tmp_path)
    sweep = tmp_path / "sweep"
    first, second = rows(sweep)
    assert (first["status"], second["status"]) == ("done", "running")  # what a kill leaves: the row it had
    trial = sweep / second["folder"]
    assert (trial / "seed_10" / "config.yaml").is_file() and not (trial / "seed_10" / "summary.json").exists()
    assert not (trial / "seed_11").exists()
    before = {p: p.stat().st_mtime_ns for p in summaries(sweep)}
    assert len(before) == 2

    result = run_main(*command, cwd=tmp_path)  # the same command: the sweep goes on
    assert result.returncode == 0, result.stderr
    assert result.stderr.count("finished earlier (summary.json); skipped") == 2
    assert "seed_10: killed earlier; resuming it from its last checkpoint" in result.stderr
    assert all(p.stat().st_mtime_ns == t for p, t in before.items())  # finished runs untouched
    assert len(summaries(sweep)) == 4
    first, second = rows(sweep)
    assert (first["status"], second["status"]) == ("done", "done")
    values = [json.loads((trial / f"seed_{s}" / "summary.json").read_text())["eval"]["max_reward"] for s in (10, 11)]
    assert float(second["objective"]) == pytest.approx(sum(values) / 2)
    assert json.loads((trial / "seed_11" / "summary.json").read_text())["seed"] == 11

    rescored = run_main(
        *command[: -len(TINY) - 2], "objective=max_reward", *TINY, "hydra.sweep.dir=sweep", cwd=tmp_path
    )
    assert rescored.returncode == 0, rescored.stderr  # another objective: the same folders, nothing run again
    assert rescored.stderr.count("skipped") == 4 and len(summaries(sweep)) == 4
    assert all(r["status"] == "done" for r in rows(sweep))


def test_ctrl_c_in_a_sweep_names_the_command_that_continues_the_whole_sweep(tmp_path, monkeypatch):
    import shlex
    import signal

    from unified.common.errors import Interrupted
    from unified.loop.experiment import Experiment

    finish, calls = Experiment.finish, [0]

    def interrupted(self):
        calls[0] += 1
        if calls[0] == 2:  # the second trial: Ctrl-C after its last checkpoint
            raise Interrupted(signal.SIGINT, self.run_dir, self.frames)
        return finish(self)

    with monkeypatch.context() as m:
        m.setattr(Experiment, "finish", interrupted)
        stopped = run_main("-m", "seed=0,1", *TINY, "hydra.sweep.dir=sweep", cwd=tmp_path)
    assert stopped.returncode == 128 + signal.SIGINT
    assert f"sweep folder: {tmp_path / 'sweep'}" in stopped.stdout
    line = stopped.stderr.strip().splitlines()[-1]
    assert "continue the sweep with `unified-run -m " in line and "resume=true hydra.run.dir" not in line
    command = shlex.split(line.split("`")[1])
    assert command[-1] == f"hydra.sweep.dir={tmp_path / 'sweep'}" and "seed=0,1" in command
    continued = run_main(*command[1:], cwd=tmp_path)  # what the line says: the sweep goes on
    assert continued.returncode == 0, continued.stderr
    assert "finished earlier (summary.json); skipped" in continued.stderr
    assert "killed earlier; resuming it from its last checkpoint" in continued.stderr
    assert len(summaries(tmp_path / "sweep")) == 2


@pytest.mark.parametrize("state", ["finished", "killed"])
def test_a_trial_whose_config_yaml_was_edited_is_refused_naming_the_key(tmp_path, monkeypatch, state):
    command = ["-m", "seed=0", OBJECTIVE, *TINY, "hydra.sweep.dir=sweep"]
    if state == "killed":
        with monkeypatch.context() as m:
            kill_at_finish(m, 1)
            with pytest.raises(Killed):
                run_main(*command, cwd=tmp_path)
    else:
        assert run_main(*command, cwd=tmp_path).returncode == 0
    (config,) = (tmp_path / "sweep").rglob("config.yaml")
    text = config.read_text()
    assert "  gamma: 0.99\n" in text
    config.write_text(text.replace("  gamma: 0.99\n", "  gamma: 0.5\n"))
    before = {p: p.read_bytes() for p in (tmp_path / "sweep").rglob("*") if p.is_file() and p.name != "sweep.csv"}
    result = run_main(*command, cwd=tmp_path)
    assert result.returncode == 2
    assert f"holds a {state} run with algo.gamma=0.5, not 0.99: this sweep folder ran another config" in one_line(
        result
    )
    assert {p: p.read_bytes() for p in before} == before  # nothing resumed, nothing cut back


# ---------------------------------------------------------------------------------------------- Optuna
@pytest.mark.scale
def test_an_optuna_study_on_sqlite_is_killed_and_continued(tmp_path, monkeypatch):
    pytest.importorskip("optuna", reason="the Optuna sweeper is the .[hpo] extra: pip install -e '.[hpo]'")
    pytest.importorskip("hydra_plugins.hydra_optuna_sweeper", reason="hydra-optuna-sweeper is the .[hpo] extra")
    command = [
        "-m",
        "hydra/sweeper=optuna_study",
        "hydra.sweeper.n_trials=3",
        "hydra.sweeper.sampler.seed=0",
        "algo.lr=tag(log,interval(1e-4,1e-2))",
        "algo.epochs=range(2,6)",
        "trial.seeds=2",
        OBJECTIVE,
        *TINY,
        "hydra.sweep.dir=sweep",
    ]
    with monkeypatch.context() as m:
        kill_at_finish(m, 4)  # the second trial's second seed dies
        with pytest.raises(Killed):
            run_main(*command, cwd=tmp_path)
    sweep = tmp_path / "sweep"
    assert (sweep / "optuna.db").is_file() and len(summaries(sweep)) == 3

    result = run_main(*command, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "continuing the study" in result.stderr and "1 of 3 trials finished" in result.stderr
    assert "killed earlier; resuming it from its last checkpoint" in result.stderr
    assert len(summaries(sweep)) == 6  # 3 trials x 2 seeds, none run twice

    with open(sweep / "optuna_trials.csv", newline="") as fh:
        trials = list(csv.DictReader(fh))
    assert [t["state"] for t in trials] == ["COMPLETE", "FAIL", "COMPLETE", "COMPLETE"]  # #1 killed, run again as #2
    killed, again = trials[1], trials[2]
    assert (killed["algo.lr"], killed["algo.epochs"], killed["folder"]) == (
        again["algo.lr"],
        again["algo.epochs"],
        again["folder"],
    )
    for t in (trials[0], *trials[2:]):
        assert t["status"] == "done" and (sweep / t["folder"] / "seed_0" / "summary.json").is_file()
    got = rows(sweep)
    assert len(got) == 3 and all(r["status"] == "done" for r in got)
    for t in (trials[0], *trials[2:]):
        (row,) = [r for r in got if r["folder"] == t["folder"]]
        assert float(row["objective"]) == pytest.approx(float(t["value"]))
    results = yaml.safe_load((sweep / "optimization_results.yaml").read_text())
    assert results["best_value"] == pytest.approx(max(float(t["value"]) for t in trials if t["state"] == "COMPLETE"))
    assert_jobs_are_trial_numbers(sweep)


def assert_jobs_are_trial_numbers(sweep: Path) -> None:
    """Each row of sweep.csv has the number of the study's trial that ran it (optuna.db), and that trial's values."""
    import optuna

    study = optuna.load_study(study_name="unified", storage=f"sqlite:///{sweep / 'optuna.db'}")
    numbered = {t.number: t for t in study.get_trials(deepcopy=False)}
    for row in rows(sweep):
        trial = numbered[int(row["job"])]
        given = dict(o.split("=", 1) for o in row["overrides"].split())
        assert trial.state.name == "COMPLETE" and float(row["objective"]) == pytest.approx(trial.value), row
        assert all(given[k] == str(v) for k, v in trial.params.items()), (row, trial.params)


OPTUNA = [
    "-m",
    "hydra/sweeper=optuna_study",
    "hydra.sweeper.n_trials=1",
    "algo.lr=tag(log,interval(1e-4,1e-2))",
    OBJECTIVE,
    *TINY,
    "hydra.sweep.dir=sweep",
]


@pytest.mark.parametrize("damage", ["truncated", "random bytes"])
def test_a_damaged_optuna_db_is_one_line_naming_it(tmp_path, damage):
    optuna = pytest.importorskip("optuna", reason="the Optuna sweeper is the .[hpo] extra: pip install -e '.[hpo]'")
    pytest.importorskip("hydra_plugins.hydra_optuna_sweeper", reason="hydra-optuna-sweeper is the .[hpo] extra")
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "multirun.yaml").write_text("{}\n")  # an earlier sweep's folder
    db = sweep / "optuna.db"
    if damage == "truncated":
        optuna.logging.set_verbosity(optuna.logging.WARNING)
        study = optuna.create_study(study_name="unified", storage=f"sqlite:///{db}", direction="maximize")
        study.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=3)
        db.write_bytes(db.read_bytes()[: db.stat().st_size // 2])
    else:
        db.write_bytes(bytes(range(256)) * 16)
    before = db.read_bytes()
    result = run_main(*OPTUNA, cwd=tmp_path)
    assert result.returncode == 2
    assert one_line(result).startswith("unified-run: error: sweep/optuna.db is not a readable Optuna study (")
    assert one_line(result).endswith("); move it away to start the study over, or pass a new hydra.sweep.dir")
    assert db.read_bytes() == before and not [p for p in sweep.iterdir() if p.is_dir()]


def test_the_worked_example_and_the_presets_compose():
    pytest.importorskip("hydra_plugins.hydra_optuna_sweeper", reason="hydra-optuna-sweeper is the .[hpo] extra")
    cfg = compose_config(["sweep=cartpole_ppo"])
    assert cfg.objective == "eval.max_episode_return" and cfg.trial.seeds == 3 and cfg.algo.name == "ppo"
    hydra_cfg = _hydra(["sweep=cartpole_ppo"])
    assert hydra_cfg.sweeper._target_ == sweeps.PLUGIN_MODULE + ".OptunaSweeper" and hydra_cfg.sweeper.n_trials == 20
    assert set(hydra_cfg.sweeper.params) == {"algo.lr", "algo.clip_epsilon", "algo.epochs"}
    assert str(hydra_cfg.sweeper.direction) == "maximize"
    assert hydra_cfg.sweeper.storage.startswith("sqlite:///") and hydra_cfg.sweeper.storage.endswith("/optuna.db")


def test_the_slurm_preset_takes_its_cpus_from_threads():
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="hydra-submitit-launcher is the .[slurm] extra")
    launcher = _hydra(["hydra/launcher=slurm", "threads=3"]).launcher
    assert launcher._target_.endswith("SlurmLauncher") and launcher.cpus_per_task == 3 and launcher.partition is None
    assert launcher.max_num_timeout > 0 and launcher.submitit_folder.endswith("/.submitit/%j")


def test_slurm_without_slurm_is_one_line_and_leaves_no_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path / "no-bin"))  # no srun, whatever this machine has
    result = run_main("-m", "hydra/launcher=slurm", "seed=0,1", *TINY, cwd=tmp_path)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    [line] = result.stderr.strip().splitlines()
    assert "hydra/launcher=slurm needs SLURM (no srun on PATH)" in line and "submitit_local" in line
    assert list(tmp_path.iterdir()) == []


def _hydra(overrides: list[str]):
    from unified.config.schemas import compose_config as compose

    return compose(overrides, return_hydra_config=True).hydra


# ---------------------------------------------------------------------------------------------- launchers
@pytest.mark.scale
def test_submitit_local_runs_two_trials(tmp_path):
    pytest.importorskip("submitit", reason="submitit is the .[slurm] extra: pip install -e '.[slurm]'")
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="hydra-submitit-launcher is the .[slurm] extra")
    sweep = tmp_path / "sweep"
    result = run_cli(
        "-m",
        "hydra/launcher=submitit_local",
        "seed=0,1",
        OBJECTIVE,
        *TINY,
        f"hydra.sweep.dir={sweep}",
        cwd=tmp_path,
        timeout=400,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    got = rows(sweep)
    assert [r["status"] for r in got] == ["done", "done"]
    assert [json.loads((sweep / r["folder"] / "summary.json").read_text())["seed"] for r in got] == [0, 1]
    assert (sweep / ".submitit").is_dir() and not (sweep / ".submitit" / "%j").exists()  # no literal %j folder


@pytest.mark.scale
def test_ray_launcher_runs_two_trials_on_an_in_process_ray(tmp_path, monkeypatch):
    pytest.importorskip(
        "ray", reason="Ray is the .[ray] extra, outside .[test]: `make test-ray` (CI) installs it and runs this test"
    )
    pytest.importorskip("hydra_plugins.hydra_ray_launcher", reason="hydra-ray-launcher is the .[ray] extra")
    monkeypatch.setenv(
        "RAY_AUTH_TOKEN", os.urandom(16).hex()
    )  # Ray 2.61's token auth, without writing ~/.ray/auth_token
    sweep = tmp_path / "sweep"
    result = run_cli(
        "-m",
        "hydra/launcher=ray_cluster",
        "hydra.launcher.ray.init.num_cpus=2",
        "seed=0,1",
        OBJECTIVE,
        *TINY,
        f"hydra.sweep.dir={sweep}",
        cwd=tmp_path,
        timeout=400,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    got = rows(sweep)
    assert [r["status"] for r in got] == ["done", "done"]
    assert [json.loads((sweep / r["folder"] / "summary.json").read_text())["seed"] for r in got] == [0, 1]
