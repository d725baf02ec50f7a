"""Sweeps (`unified-run -m ...`): what one trial does, and the sweep folder's own files.

A trial is one set of overrides that Hydra's sweeper picked (a grid point, an Optuna suggestion). It
runs `trial.seeds` runs (seeds seed, seed+1, ...; with one seed the trial's folder is its run folder,
with more, each run is TRIAL/seed_<seed>/), reads `objective` (a dotted key of each run's
summary.json) and returns their `trial.aggregate` as the trial's value, the float Optuna needs.

Run into an existing sweep folder (the same command, `hydra.sweep.dir=SWEEP`), a trial skips each run
that finished (its summary.json), resumes one that was killed from its last checkpoint, and runs the
rest. `sweep.csv` in the sweep folder has one row a trial: its overrides, status, value, folder and,
for a failed trial, its error line; every launcher's processes update it under a file lock.

`OptunaSweeper` is Hydra's Optuna sweeper (hydra-optuna-sweeper), made to continue a study: run
again into the same sweep folder, it runs only the trials still missing from `n_trials`, first the
ones killed with the previous run (same parameters, so the same folder, resumed), and writes
`optuna_trials.csv` beside the plugin's optimization_results.yaml.

Nothing here imports torch at import time: the objective is read from JSON, and training (unified.loop.launch)
is imported when a run starts.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Optional, Sequence

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from unified.common.errors import Interrupted, UserError, one_line
from unified.common.locks import LOCK_FILE
from unified.config.run_folder import flat_config
from unified.config.schemas import override_key
from unified.config.settings import MAX_SEED

SWEEP_CSV = "sweep.csv"
COLUMNS = ("job", "folder", "overrides", "status", "objective", "values", "seeds", "error", "updated")
# the keys a sweep may change between two runs into one folder without changing what a finished run computed
RESCORED = ("objective", "objective_direction", "trial")
NOT_COMPARED = ("resume", "train", "progress", "checkpoint", *RESCORED)
KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")


# ---------------------------------------------------------------------------------------------- the objective
def check_objective(key: Optional[str]) -> None:
    """A dotted key (eval.max_episode_return) or None; anything else is refused before a run starts."""
    if key is not None and not KEY.fullmatch(str(key)):
        raise UserError(
            f"objective={key} is not a dotted key of summary.json; pass e.g. objective=eval.max_episode_return "
            "(or max_reward, time_to_max; goal envs: eval.max_success_rate, eval.last_success_rate)"
        )


def objective_value(summary: dict, key: str, where: str = "summary.json") -> float:
    """The number at `key` (dotted) in a run's summary; a missing, null, non-numeric or non-finite value is one line
    (never scored as nan)."""
    node: Any = summary
    for i, part in enumerate(key.split(".")):
        if not isinstance(node, dict) or part not in node:
            known = ", ".join(numeric_keys(summary)) or "none"
            raise UserError(
                f"objective={key}: {where} has no {'.'.join(key.split('.')[: i + 1])}; its numeric keys: {known}"
            )
        node = node[part]
    if node is None:
        raise UserError(
            f"objective={key} is null in {where} (not measured in this run, e.g. no evaluation or no closed "
            "window: raise train.frames, or pick another objective)"
        )
    if isinstance(node, bool) or not isinstance(node, (int, float)) or not math.isfinite(node):
        raise UserError(f"objective={key} is {node!r} in {where}, not a finite number; pick a numeric key")
    return float(node)


def numeric_keys(summary: dict, prefix: str = "") -> list[str]:
    """The dotted keys of a summary whose values are numbers (or null: not measured this time)."""
    keys = []
    for name, value in summary.items():
        if isinstance(value, dict):
            keys += numeric_keys(value, f"{prefix}{name}.")
        elif value is None or (isinstance(value, (int, float)) and not isinstance(value, bool)):
            keys.append(f"{prefix}{name}")
    return keys


def aggregate(values: Sequence[float], how: str = "mean") -> float:
    """mean, iqm (the mean of the middle 50%, as scipy.stats.trim_mean(values, 0.25) and rliable) or median."""
    ordered = sorted(float(v) for v in values)
    n = len(ordered)
    if not n:
        raise ValueError("no values to aggregate")
    if how == "median":
        return ordered[n // 2] if n % 2 else (ordered[n // 2 - 1] + ordered[n // 2]) / 2
    cut = int(0.25 * n) if how == "iqm" else 0
    kept = ordered[cut : n - cut]
    return sum(kept) / len(kept)


# ---------------------------------------------------------------------------------------------- one trial
@dataclass
class Trial:
    """What a trial (or a single run) did: its runs' summaries, where they are, its value."""

    folder: Path
    summaries: list[dict] = field(default_factory=list)
    folders: list[Path] = field(default_factory=list)
    values: list[float] = field(default_factory=list)
    value: Optional[float] = None  # the aggregate of `values`; None without an objective
    skipped: int = 0  # runs found finished
    resumed: int = 0  # runs continued from a checkpoint

    def returned(self):
        """What the task returns to Hydra's sweeper: the value (a float, for Optuna) with an objective, else the
        summary (one seed) or the seeds' summaries."""
        if self.value is not None:
            return self.value
        return self.summaries[0] if len(self.summaries) == 1 else {"runs": self.summaries}

    def lines(self, cfg: DictConfig) -> list[str]:
        """What the CLI prints after the results table."""
        out = []
        if self.skipped or self.resumed:
            out.append(f"runs already finished, skipped: {self.skipped}; resumed from a checkpoint: {self.resumed}")
        if self.value is not None:
            how = (
                ""
                if len(self.values) == 1
                else f" ({cfg.trial.aggregate} of {len(self.values)} seeds: "
                + ", ".join(f"{v:.6g}" for v in self.values)
                + ")"
            )
            out.append(f"objective {cfg.objective} = {self.value:.6g}{how}")
        out.append(f"run folder: {self.folder}" if len(self.folders) <= 1 else f"trial folder: {self.folder}")
        return out


def run_single(cfg: DictConfig, run_dir: Path, overrides: Sequence[str]) -> Trial:
    """`unified-run` without -m: one run, as always; with an objective, its value too."""
    from unified.loop.launch import run_experiment

    check_objective(cfg.objective)
    if cfg.trial.seeds > 1:
        raise UserError(
            f"trial.seeds={cfg.trial.seeds} runs several seeds per trial of a sweep: add -m "
            "(e.g. unified-run -m trial.seeds=3 ...), or run one seed with seed=N"
        )
    summary = run_experiment(cfg, run_dir, overrides=overrides)
    trial = Trial(folder=run_dir, summaries=[summary], folders=[run_dir])
    if cfg.objective is not None and cfg.mode == "train":
        trial.values = [objective_value(summary, str(cfg.objective), str(run_dir / "summary.json"))]
        trial.value = trial.values[0]
    return trial


def run_trial(
    cfg: DictConfig,
    trial_dir: Path,
    overrides: Sequence[str],
    *,
    sweep_dir: Path,
    job: int,
    launch_cwd: Optional[str] = None,
) -> Trial:
    """One trial of a sweep: its seeds' runs in `trial_dir` (skipped when finished, resumed when killed), its
    row in SWEEP/sweep.csv, and its value. A UserError is recorded in the row, then raised (the CLI prints
    its one line); so is an interruption."""
    given = [o for o in overrides if not o.startswith("hydra")]
    if launch_cwd and not Path(sweep_dir).is_absolute() and Path.cwd() != Path(launch_cwd):
        sweep_dir, trial_dir = _from_launch_folder(Path(sweep_dir), Path(trial_dir), Path(launch_cwd))
    row = {
        "job": job,
        "folder": _relative(trial_dir, sweep_dir),
        "overrides": " ".join(given),
        "seeds": cfg.trial.seeds,
    }
    record(sweep_dir, {**row, "status": "running"})
    trial = Trial(folder=trial_dir)
    try:
        check_objective(cfg.objective)
        seeds = [cfg.seed + k for k in range(cfg.trial.seeds)]
        if seeds[-1] > MAX_SEED:
            raise UserError(
                f"seed={cfg.seed} with trial.seeds={cfg.trial.seeds} runs seeds up to {seeds[-1]}, above "
                f"{MAX_SEED}; pass a lower seed"
            )
        for seed in seeds:
            run_dir = trial_dir if len(seeds) == 1 else trial_dir / f"seed_{seed}"
            summary = _run_seed(cfg, seed, run_dir, given, trial)
            trial.summaries.append(summary)
            trial.folders.append(run_dir)
            if cfg.objective is not None:  # after each seed: a key the summary lacks costs one run, not all
                trial.values.append(
                    objective_value(summary, str(cfg.objective), str(_relative(run_dir / "summary.json", sweep_dir)))
                )
        if trial.values:
            trial.value = aggregate(trial.values, str(cfg.trial.aggregate))
    except UserError as err:
        record(sweep_dir, {**row, **_values(trial), "status": "failed", "error": str(err)})
        raise
    except Interrupted as err:
        record(sweep_dir, {**row, **_values(trial), "status": "interrupted", "error": str(err)})
        raise
    except Exception as err:  # a bug: its traceback follows from Hydra; the row says which trial
        line = (str(err).strip().splitlines() or [""])[0]
        record(sweep_dir, {**row, **_values(trial), "status": "crashed", "error": f"{type(err).__name__}: {line}"})
        raise
    record(sweep_dir, {**row, **_values(trial), "status": "done"})
    return trial


def _from_launch_folder(sweep_dir: Path, trial_dir: Path, launch_cwd: Path) -> tuple[Path, Path]:
    """A relative sweep folder on a launcher that runs trials in folders of its own (Ray's workers): the sweep folder
    under the folder the sweep was started in. The empty folders Hydra made under the worker's are removed."""
    here = Path.cwd() / sweep_dir
    sub = Path(trial_dir).absolute().relative_to(here)
    stray = Path.cwd() / sweep_dir.parts[0]
    for folder in [here / sub, *(here / sub).parents]:
        if folder == stray.parent:
            break
        try:
            folder.rmdir()  # only an empty folder
        except OSError:
            break
    return launch_cwd / sweep_dir, launch_cwd / sweep_dir / sub


def _values(trial: Trial) -> dict:
    return {
        "objective": "" if trial.value is None else repr(trial.value),
        "values": ";".join(repr(v) for v in trial.values),
    }


def _run_seed(cfg: DictConfig, seed: int, run_dir: Path, overrides: list[str], trial: Trial) -> dict:
    """One run of a trial: read back when it finished, resumed when it was killed, else run."""
    from unified.loop.launch import run_experiment

    seeded = cfg.copy()
    seeded.seed = seed
    seed_overrides = [
        o for o in overrides if override_key(o) != "seed" and not override_key(o).startswith(RESCORED)
    ] + [f"seed={seed}"]
    summary_path = run_dir / "summary.json"
    if summary_path.is_file():
        _check_same_run(seeded, run_dir)
        try:  # JSON only: nothing in a run folder is unpickled
            summary = json.loads(summary_path.read_text(encoding="utf-8"))
        except (OSError, ValueError, UnicodeDecodeError) as err:
            raise UserError(
                f"unreadable {summary_path} ({type(err).__name__}); delete it to run that seed again"
            ) from None
        if not isinstance(summary, dict):
            raise UserError(f"{summary_path} holds no summary; delete it to run that seed again")
        trial.skipped += 1
        print(f"{run_dir}: finished earlier (summary.json); skipped", file=sys.stderr, flush=True)
        return summary
    if (run_dir / "config.yaml").is_file():  # killed: continue from its checkpoint (or start over before the first)
        _check_same_run(seeded, run_dir, "killed")
        run_cfg = _read_config(run_dir)
        for key in RESCORED:  # keep the run's own (resume refuses a changed key); they do not change what it computes
            if key in run_cfg:
                OmegaConf.update(seeded, key, run_cfg[key], merge=True)
        seeded.resume = True
        trial.resumed += 1
        print(f"{run_dir}: killed earlier; resuming it from its last checkpoint", file=sys.stderr, flush=True)
        return run_experiment(seeded, run_dir, overrides=seed_overrides)
    return run_experiment(seeded, run_dir, overrides=seed_overrides)


def _check_same_run(cfg: DictConfig, run_dir: Path, state: str = "finished") -> None:
    """A finished run is reused, and a killed one resumed, only when it ran this config (budgets, checkpoints and
    the objective may differ)."""
    now, before = _plain(cfg), _plain(_read_config(run_dir))
    chooses = (
        {"network"} if now.get("network.name") == "auto" else set()
    )  # network=auto: the run's config.yaml names its pick
    for key in sorted(k for k in set(now) & set(before) if k.split(".")[0] not in chooses):
        if now[key] != before[key]:
            raise UserError(
                f"{run_dir} holds a {state} run with {key}={before[key]!r}, not {now[key]!r}: this sweep folder "
                "ran another config; pass a new hydra.sweep.dir, or the overrides of that sweep"
            )


def _read_config(run_dir: Path) -> DictConfig:
    from unified.common.safe_io import read_run_config

    return read_run_config(run_dir / "config.yaml", fix="delete that run folder to run it again")


def _plain(cfg: DictConfig) -> dict:
    """The config as flat dotted keys of plain YAML values, without the keys NOT_COMPARED."""
    return flat_config(cfg, NOT_COMPARED)


def _relative(path: Path, top: Path) -> str:
    try:
        return str(Path(path).absolute().relative_to(Path(top).absolute()))
    except ValueError:
        return str(path)


# ---------------------------------------------------------------------------------------------- sweep.csv
@contextmanager
def _locked(sweep_dir: Path) -> Iterator[None]:
    """An exclusive lock on the sweep's rows, across the processes of any launcher (joblib, submitit, Ray)."""
    import fcntl

    sweep_dir.mkdir(parents=True, exist_ok=True)
    with open(sweep_dir / f".{SWEEP_CSV}.lock", "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def read_rows(sweep_dir: Path) -> list[dict]:
    """SWEEP/sweep.csv's rows (none when it has none yet)."""
    path = Path(sweep_dir) / SWEEP_CSV
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def record(sweep_dir: Path, row: dict) -> None:
    """Writes `row` into SWEEP/sweep.csv: in place of the row of the same folder (a trial run again), else added."""
    sweep_dir = Path(sweep_dir)
    row = {k: ("" if row.get(k) is None else str(row.get(k))) for k in COLUMNS} | {
        "updated": time.strftime("%Y-%m-%dT%H:%M:%S")
    }
    with _locked(sweep_dir):
        rows = [r for r in read_rows(sweep_dir) if r.get("folder") != row["folder"]] + [row]
        rows.sort(key=lambda r: (int(r["job"]) if str(r.get("job", "")).isdigit() else 1 << 30, r.get("folder", "")))
        tmp = sweep_dir / f".{SWEEP_CSV}.{os.getpid()}.tmp"
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            writer = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)
        tmp.replace(sweep_dir / SWEEP_CSV)


def forget_refused(sweep_dir: Path) -> bool:
    """When every trial of the sweep was refused before it ran (only `failed` rows, none with a folder, nothing else
    in the folder but Hydra's multirun.yaml), removes sweep.csv: a command of mistakes leaves no folder behind.
    Returns whether it did."""
    sweep_dir = Path(sweep_dir)
    if not (sweep_dir / SWEEP_CSV).is_file():
        return False
    with _locked(sweep_dir):
        rows = read_rows(sweep_dir)
        others = {p.name for p in sweep_dir.iterdir()} - {SWEEP_CSV, f".{SWEEP_CSV}.lock", "multirun.yaml", LOCK_FILE}
        if not rows or others or any(r.get("status") != "failed" for r in rows):
            return False
        (sweep_dir / SWEEP_CSV).unlink()
    (sweep_dir / f".{SWEEP_CSV}.lock").unlink(missing_ok=True)
    return True


# ---------------------------------------------------------------------------------------------- Optuna
PLUGIN_MODULE = "hydra_plugins.unified_sweeps"  # Hydra instantiates sweepers only from the hydra_plugins namespace


class OptunaStudy(Callback):
    """conf/hydra/sweeper/optuna_study.yaml's callback: registers `OptunaSweeper` with Hydra's plugins (as
    hydra_plugins.unified_sweeps.OptunaSweeper, since Hydra takes a sweeper only from that namespace) before Hydra
    instantiates the sweeper; the plugin and optuna are imported only by a sweep that asks for them."""

    def __init__(self) -> None:
        import types

        from hydra.core.plugins import Plugins

        sweeper = _optuna_sweeper()
        module = sys.modules.setdefault(
            PLUGIN_MODULE, types.ModuleType(PLUGIN_MODULE)
        )  # where Hydra's instantiate finds it
        module.OptunaSweeper = sweeper
        Plugins.instance().register(sweeper)


class _KeepReturns:
    """The sweeper's launcher, keeping every JobReturn (the plugin drops the failed ones after telling Optuna)."""

    def __init__(self, launcher):
        self.launcher, self.returns = launcher, []

    def launch(self, job_overrides, initial_job_idx):
        returns = self.launcher.launch(job_overrides, initial_job_idx=initial_job_idx)
        self.returns.extend(returns)
        return returns

    def __getattr__(self, name):
        return getattr(self.launcher, name)


_OPTUNA_SWEEPER: list = []
KILLED = "killed"  # an Optuna trial's user attribute: it was killed with its sweep and run again as a new trial


def _optuna_sweeper() -> type:
    if _OPTUNA_SWEEPER:
        return _OPTUNA_SWEEPER[0]
    try:
        from hydra_plugins.hydra_optuna_sweeper.optuna_sweeper import OptunaSweeper as Base
    except ImportError:
        raise UserError("hydra/sweeper=optuna needs the Optuna sweeper: pip install -e '.[hpo]'") from None

    class OptunaSweeper(Base):
        """hydra-optuna-sweeper's sweeper, continuing its study (conf/hydra/sweeper/optuna.yaml: sqlite in the sweep
        folder): run again into that folder, it runs the trials missing from n_trials, the killed ones first with
        their own parameters. A failing trial does not stop the others; the sweep fails at its end."""

        def setup(self, *, hydra_context, task_function, config: DictConfig) -> None:
            super().setup(hydra_context=hydra_context, task_function=task_function, config=config)
            self.sweeper.launcher = _KeepReturns(self.sweeper.launcher)

        def sweep(self, arguments: list[str]) -> None:
            import optuna

            impl, config = self.sweeper, self.sweeper.config
            if config.get("objective") is None:
                raise UserError(
                    "hydra/sweeper=optuna needs a value to optimise: pass objective=KEY (a dotted key of summary.json, "
                    "e.g. objective=eval.max_episode_return)"
                )
            check_objective(config.objective)
            sweep_dir = Path(str(config.hydra.sweep.dir))
            sweep_dir.mkdir(parents=True, exist_ok=True)
            OmegaConf.save(
                config, sweep_dir / "multirun.yaml"
            )  # as Hydra's basic sweeper: marks a sweep folder (RunFolders)
            done = 0
            if impl.storage is not None:
                with _readable_study(impl.storage):
                    try:
                        study = optuna.load_study(study_name=impl.study_name, storage=impl.storage)
                    except KeyError:  # a new study
                        study = None
                    if study is not None:
                        done = _requeue_killed(study)
                        impl.job_idx = _next_trial_number(study)  # hydra.job.num is the Optuna trial's number
                    if hasattr(
                        impl.sampler, "reseed_rng"
                    ):  # a seeded sampler would suggest the first run's trials again
                        impl.sampler.reseed_rng()
                    print(
                        f"optuna: continuing the study in {impl.storage}: {done} of {impl.n_trials} trials finished",
                        file=sys.stderr,
                        flush=True,
                    )
            impl.n_trials = max(0, impl.n_trials - done)
            launcher = impl.launcher
            try:
                super().sweep(arguments)
            except ValueError:  # "No trials are completed yet": every trial failed; the first failure says why
                if not any(r.status.name == "FAILED" for r in launcher.returns):
                    raise
            finally:
                if impl.storage is not None:
                    write_optuna_trials(impl.storage, impl.study_name, sweep_dir)
            for ret in launcher.returns:
                if ret.status.name == "FAILED":
                    # raises the trial's exception (TrialFailed: its line was printed), as the basic sweeper does
                    ret.return_value

    OptunaSweeper.__module__, OptunaSweeper.__qualname__ = PLUGIN_MODULE, "OptunaSweeper"
    _OPTUNA_SWEEPER.append(OptunaSweeper)
    return OptunaSweeper


def _requeue_killed(study) -> int:
    """Marks the trials killed with the previous run failed and queues their parameters again (the same folder,
    resumed); returns how many trials had finished."""
    import optuna

    done = 0
    for t in study.get_trials(deepcopy=False):
        if t.state == optuna.trial.TrialState.RUNNING:  # killed with the previous run: again, same folder
            study._storage.set_trial_user_attr(t._trial_id, KILLED, True)
            study._storage.set_trial_state(t._trial_id, optuna.trial.TrialState.FAIL)
            study.enqueue_trial(t.params)
        elif t.state.is_finished() and not t.user_attrs.get(KILLED):
            done += 1
    return done


def _next_trial_number(study) -> int:
    """The number of the trial study.ask() gives next: the first queued one (the killed trials queued again, which
    come after every trial asked before), else a new one after the last."""
    import optuna

    trials = study.get_trials(deepcopy=False)
    waiting = [t.number for t in trials if t.state == optuna.trial.TrialState.WAITING]
    return min(waiting) if waiting else len(trials)


@contextmanager
def _readable_study(storage: str) -> Iterator[None]:
    """A damaged or foreign study database (a truncated or random optuna.db) is one line naming it."""
    import sqlalchemy.exc

    try:
        yield
    except sqlalchemy.exc.SQLAlchemyError as err:
        where = storage[len("sqlite:///") :] if storage.startswith("sqlite:///") else storage
        reason = one_line(str(getattr(err, "orig", None) or err).splitlines()[0], 80)
        raise UserError(
            f"{where} is not a readable Optuna study ({reason}); move it away to start the study over, "
            "or pass a new hydra.sweep.dir"
        ) from None


def write_optuna_trials(storage: str, study_name: Optional[str], sweep_dir: Path) -> Path:
    """SWEEP/optuna_trials.csv: every trial of the study (number, state, value, params) and its folder
    (from sweep.csv)."""
    import optuna

    study = optuna.load_study(study_name=study_name, storage=storage)
    trials = study.get_trials(deepcopy=False)
    names = sorted({name for t in trials for name in t.params})
    rows = read_rows(sweep_dir)
    parsed = [(dict(o.split("=", 1) for o in r["overrides"].split() if "=" in o), r) for r in rows]
    path = sweep_dir / "optuna_trials.csv"
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(["number", "state", "value", *names, "folder", "status"])
        for t in trials:
            params = {k: str(v) for k, v in t.params.items()}
            match = next(
                (r for given, r in parsed if params and all(given.get(k) == v for k, v in params.items())), None
            )
            writer.writerow(
                [
                    t.number,
                    t.state.name,
                    "" if t.value is None else repr(t.value),
                    *(t.params.get(n, "") for n in names),
                    match["folder"] if match else "",
                    match["status"] if match else "",
                ]
            )
    return path
