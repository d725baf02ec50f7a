"""`unified-run`: the Hydra app. It turns a config into an experiment and reports user mistakes
as one line on stderr with exit status 2 (3: training became nan / inf); the library
(unified.loop.launch, then unified.loop.experiment) does the work.

A refused command leaves no folder behind: the `RunFolders` callback (conf/config.yaml
hydra.callbacks) checks the values and the run folder before Hydra creates the folder, and notes
which folders Hydra is about to create, so that a mistake found later removes them again. In a sweep
(-m) a failing trial is one line; the other trials still run, and the command exits non-zero at the end.
"""

from __future__ import annotations

import os
import re
import sys
import traceback
from pathlib import Path
from typing import Optional

import hydra
import yaml
from hydra.core.hydra_config import HydraConfig
from hydra.errors import HydraException, OverrideParseException
from hydra.experimental.callback import Callback
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from unified.common.errors import SHOWN_CHARS, Interrupted, UserError, one_line_text, short
from unified.common.locks import acquire
from unified.config.schemas import store_schemas
from unified.config.settings import CONF_DIR

store_schemas()


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="config")
def _task(cfg: DictConfig):
    from unified import sweeps

    hydra_cfg = HydraConfig.get()
    run_dir = Path(hydra_cfg.runtime.output_dir)
    multirun = hydra_cfg.mode == RunMode.MULTIRUN
    overrides = list(hydra_cfg.overrides.task)
    try:
        if multirun:  # a sweep's trial (unified.sweeps): its seeds, its row in sweep.csv, its objective
            trial = sweeps.run_trial(
                cfg,
                run_dir,
                overrides,
                sweep_dir=Path(str(hydra_cfg.sweep.dir)),
                job=hydra_cfg.job.num,
                launch_cwd=hydra_cfg.runtime.cwd,
            )
        else:
            trial = sweeps.run_single(cfg, run_dir, overrides)
    except UserError as err:
        _remove_created(run_dir, Path(str(hydra_cfg.sweep.dir)) if multirun else None)  # no empty folder for a mistake
        if multirun:  # one line now; the other trials still run, and the sweep exits non-zero at the end
            given = " ".join(o for o in overrides if not o.startswith("hydra"))
            print(f"unified-run: error: trial #{hydra_cfg.job.num} ({given}): {err}", file=sys.stderr, flush=True)
            if _CREATED.get("sweep_dir") is not None and not TrialFailed.cleanup:  # the sweep's own process
                import atexit

                # every trial refused: not even sweep.csv stays (then _remove_empty_sweep removes the folder)
                TrialFailed.cleanup, sweep_dir = True, _CREATED["sweep_dir"]
                atexit.register(
                    lambda: (
                        sweeps.forget_refused(sweep_dir)
                        and _CREATED.get("sweep_dir") == sweep_dir
                        and _remove_empty_sweep()
                    )
                )
            raise TrialFailed(err.exit_code) from None
        _fail(str(err), err.exit_code)
    except Interrupted as err:  # SIGINT / SIGTERM during training: a checkpoint was written first
        if multirun:  # the whole sweep continues (finished trials skipped, this one resumed), not this trial alone
            err = Interrupted(err.signum, err.run_dir, err.frames, how=f"continue the sweep with `{_sweep_command()}`")
        print(f"unified-run: interrupted by {err}", file=sys.stderr)
        sys.exit(128 + err.signum)
    from unified.metrics.thesis import format_table

    # mode=record returns the dataset's statistics table (thesis Tables 4, 7, 9); the others, the results table
    summaries = trial.summaries
    print(summaries[0]["table"] if "table" in summaries[0] else format_table(summaries))
    # mode=eval with eval.episodes: stdout is its one result line; the run folder's line goes to stderr
    trailer = sys.stderr if cfg.mode == "eval" and "evaluation" in summaries[0] else sys.stdout
    for line in trial.lines(cfg):
        print(line, file=trailer)
    return trial.returned()  # with an objective, a float (what Optuna's sweeper needs), else the summary


def _sweep_command() -> str:
    """The command line that runs this sweep again into its folder (which skips its finished trials)."""
    import shlex

    sweep_dir = Path(str(HydraConfig.get().sweep.dir)).absolute()
    args = [
        arg
        for arg in sys.argv[1:]
        if not arg.startswith(("hydra.sweep.dir=", "hydra/job_logging=", "hydra/hydra_logging="))
    ]
    args = [arg for arg in args if arg not in ("-m", "--multirun")]
    return shlex.join(["unified-run", "-m", *args, f"hydra.sweep.dir={sweep_dir}"])


class TrialFailed(Exception):
    """A sweep's trial stopped on a UserError, already reported in its line; the sweep exits with `exit_code`."""

    cleanup = False  # whether this process removes a sweep of refused trials only when it exits

    def __init__(self, exit_code: int = 2):
        super().__init__(exit_code)
        self.exit_code = exit_code


# the folder Hydra is about to create for the run ("run") or the sweep ("sweep"): the outermost one that
# does not exist yet (None: all exist), noted by RunFolders before Hydra creates any
_CREATED: dict[str, Optional[Path]] = {}


def _first_missing(folder: Path) -> Optional[Path]:
    folder, top = folder.absolute(), None
    while not folder.exists():
        folder, top = folder.parent, folder
    return top


def _prune_empty(folder: Path, top: Path) -> None:
    """Removes `folder` and its parents up to `top` (included) while they are empty."""
    folder, top = folder.absolute(), top.absolute()
    if folder != top and top not in folder.parents:
        return
    while True:
        try:
            folder.rmdir()  # only an empty folder
        except OSError:
            return
        if folder == top:
            return
        folder = folder.parent


def _remove_created(run_dir: Path, sweep_dir: Optional[Path]) -> None:
    """After a refused run: its folder and the empty parents Hydra made for it (in a sweep: up to the sweep's
    folder)."""
    run_dir = run_dir.absolute()
    if sweep_dir is not None:
        sweep_dir = sweep_dir.absolute()
        if sweep_dir in run_dir.parents:
            top = next(p for p in [run_dir, *run_dir.parents] if p.parent == sweep_dir)
            _prune_empty(run_dir, top)
    elif _CREATED.get("run") is not None:
        _prune_empty(run_dir, _CREATED["run"])
    elif "run" not in _CREATED and run_dir.is_dir() and not any(run_dir.iterdir()):
        run_dir.rmdir()  # not noted (no callback ran): the folder alone


def _remove_empty_sweep() -> None:
    """After a failed sweep: its folder, when it holds nothing but Hydra's multirun.yaml."""
    _release_sweep_lock()  # its lock file goes with it, so that an empty folder is empty
    sweep_dir, top = _CREATED.get("sweep_dir"), _CREATED.get("sweep")
    if sweep_dir is None or top is None:
        return
    if not sweep_dir.exists():  # the lock made it and removed it again: the empty parents made for it still go
        if sweep_dir != top.absolute():
            _prune_empty(sweep_dir.parent, top)
        return
    if not sweep_dir.is_dir():
        return
    if {p.name for p in sweep_dir.iterdir()} <= {"multirun.yaml"}:
        (sweep_dir / "multirun.yaml").unlink(missing_ok=True)
        _prune_empty(sweep_dir, top)


class RunFolders(Callback):
    """Before Hydra creates a run's folder: refuses bad values and a folder the run must not write into
    (unified.config.validation), and notes the folders Hydra will create, for `_remove_created`."""

    def on_run_start(self, config: DictConfig, **kwargs) -> None:
        from unified.config.validation import validate

        try:
            run_dir = Path(str(config.hydra.run.dir))
        except Exception:  # an interpolation only the job can resolve: the task checks the folder then
            return
        _CREATED["run"] = _first_missing(run_dir)
        try:
            validate(config, run_dir)
        except UserError as err:  # Hydra turns a callback's exceptions into warnings: exit from here
            _fail(str(err), err.exit_code)

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        from unified.config.validation import check_run_dir

        try:
            sweep_dir = Path(str(config.hydra.sweep.dir)).absolute()
        except Exception:
            return
        _CREATED["sweep"], _CREATED["sweep_dir"] = _first_missing(sweep_dir), sweep_dir
        try:  # each trial checks its own values and folder when it starts; the sweep's folder, here
            check_run_dir(
                Path(str(config.hydra.sweep.dir)), "hydra.sweep.dir", is_ours=lambda p: (p / "multirun.yaml").is_file()
            )
            _SWEEP_LOCK.append(acquire(sweep_dir, "hydra.sweep.dir"))  # one sweep at a time; held to its end
        except UserError as err:
            _fail(str(err), err.exit_code)
        print(f"sweep folder: {sweep_dir}", flush=True)

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        _release_sweep_lock()
        folder = OmegaConf.select(config, "hydra.launcher.submitit_folder", default=None)
        if folder is not None and "%j" in str(folder):  # submitit makes the literal %j folder before any job id
            try:
                Path(str(folder)).rmdir()  # only when empty: each job's own files are in its id's folder
            except OSError:
                pass


_SWEEP_LOCK: list = []  # this process's lock on its sweep's folder (unified.common.locks)


def _release_sweep_lock() -> None:
    while _SWEEP_LOCK:
        _SWEEP_LOCK.pop().release()


QUOTE_HINT = "quote a value that holds spaces, '=', ',', brackets or non-ASCII letters"


def _override_error(err: BaseException) -> Optional[str]:
    """One line for an override Hydra cannot parse, saying how to quote it; None for other errors."""
    if isinstance(err, OverrideParseException):
        override = err.override
        key, sep, value = override.partition("=")
        if not override.isprintable():  # a line break (or tab) inside an override: shown escaped, never quoted on
            return (
                f"cannot read the override '{short(override)}': it holds a line break or another unprintable "
                "character; pass the override on one line, without it"
            )
        if not sep:  # e.g. the second half of hydra.run.dir=my runs/x, split by the shell
            return (
                f"cannot read '{short(override)}' as KEY=VALUE (a space split a value in two?); {QUOTE_HINT}, "
                """e.g. 'hydra.run.dir="my runs/x"'"""
            )
        reason = str(err).strip().splitlines()[0] if str(err).strip() else "unexpected character"
        if reason.startswith("LexerNoViableAltException"):
            reason = "a character the override grammar does not allow unquoted"
        elif reason.startswith("Error parsing override"):
            reason = "not a value the override grammar reads"
        return f"cannot read the override '{short(override)}' ({reason}); {QUOTE_HINT}: {_quoted(key, value)}"
    match = re.match(r"Ambiguous value for argument '([^']*)'", str(err))
    if match:
        key, _, value = match.group(1).partition("=")
        return (
            f"'{short(match.group(1))}' holds a ',' (a sweep or a list?); to pass it as one value, "
            f"{QUOTE_HINT}: {_quoted(key, value)}; a list: {key}=[{short(value)}]; a sweep: add -m"
        )
    return None


def _quoted(key: str, value: str) -> str:
    """KEY=VALUE quoted for Hydra and, around it, for the shell (a long value as VALUE)."""
    key, value = short(key), (value if len(value) <= SHOWN_CHARS else "VALUE")
    if '"' in value:
        return f"\"{key}='{value}'\""
    return f"""'{key}="{value}"'"""


def _yaml_error(err: BaseException) -> Optional[str]:
    """One line for a config file (conf/, or a user's --config-dir) that is no plain YAML: a `!!python/...` tag is
    refused (the loader is a SafeLoader: nothing in it ran), naming the file and its line."""
    if not isinstance(err, yaml.YAMLError):
        return None
    mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
    where = f"{mark.name}, line {mark.line + 1}" if mark is not None else "a config file"
    problem = str(getattr(err, "problem", None) or getattr(err, "context", None) or type(err).__name__)
    tag = re.search(r"tag '(?:tag:yaml\.org,2002:)?([^']*)'", problem)
    if tag and tag.group(1).startswith("python/"):
        return (
            f"{where}: the tag !!{short(tag.group(1))} is refused (a config is plain data; python tags could run "
            "code, and none ran); remove the tag from that file"
        )
    return f"{where} is not plain YAML ({short(problem, 2 * SHOWN_CHARS)}); fix that file"


COMPOSITION_CRASHES = (TypeError, AssertionError, KeyError, AttributeError, IndexError)
PACKAGE = Path(__file__).resolve().parent


def _inside_hydras_composition(err: BaseException) -> bool:
    """Whether `err` is one of the COMPOSITION_CRASHES Hydra 1.3 raises from inside its composition of the command
    line (env=[1,2] or experiment=${algo.lr}: a group's value that is no name) rather than a bug of unified's:
    raised in Hydra's code, with no frame of unified's below the compose call (main, compose_config)."""
    if not isinstance(err, COMPOSITION_CRASHES):
        return False
    frames = traceback.extract_tb(err.__traceback__)
    ours = [f for f in frames if Path(f.filename).resolve().is_relative_to(PACKAGE)]
    in_hydra = bool(frames) and "hydra" in Path(frames[-1].filename).parts
    return in_hydra and (not ours or ours[-1].name in ("main", "compose_config"))


# Hydra's ValueErrors for an override it parsed but cannot apply (a group set to null, ...) or a defaults list of a
# config file (a user's --config-dir) it cannot read: user mistakes, not bugs
_HYDRA_VALUE_ERRORS = re.compile(
    r"Config group override (deletion value )?must be|In [^\n]*: (Too many keys|Missing group name)|"
    r"Unsupported (item value|type) in defaults|Invalid defaults list in|Config \S+ must be an OmegaConf config"
)


# Hydra's report of a config group option it cannot find: "Could not find 'algo/ppoo'", a blank line,
# "Available options in 'algo':", then one tab-indented option a line
_MISSING_OPTION = re.compile(
    r"Could not find '(?P<missing>[^']+)'\s*Available options in '(?P<group>[^']+)':\n"
    r"(?P<options>(?:\t[^\n]*(?:\n|$))*)"
)


def _missing_option_error(err: BaseException) -> Optional[str]:
    """`unknown GROUP=NAME; options: A, B, ...` for a group option Hydra cannot find (env=, algo=, network=,
    experiment=, logger=, ...), Hydra's own list of options kept; None for other errors."""
    match = _MISSING_OPTION.search(str(err))
    if match is None:
        return None
    group, missing = match.group("group"), match.group("missing")
    name = missing[len(group) + 1 :] if missing.startswith(group + "/") else missing
    # the typed schemas (unified.config.schemas, group schema/...) are no option a user picks
    options = sorted(
        {
            o.strip()
            for o in match.group("options").splitlines()
            if o.strip() and "/" not in o.strip() and not o.strip().startswith("schema")
        }
    )
    line = f"unknown {group}={short(name)}"
    return f"{line}; options: {', '.join(options)}" if options else f"{line}; the group has no options"


def _one_line(err: BaseException) -> Optional[str]:
    """The line `unified-run` prints for an error of Hydra, OmegaConf or a config file's YAML; None for an error
    that is no user mistake (a ValueError Hydra does not raise for an override: a bug, kept with its traceback)."""
    override = _override_error(err)
    if override is not None:
        return override
    missing = _missing_option_error(err)
    if missing is not None:
        return missing
    her = re.match(r"Could not override 'algo\.(her\w*)'", str(err))
    if her is not None:  # a key of some algorithms only: name those, not the option's fields
        return f"algo.{her.group(1)} is an option of algo=sac|td3|ddpg|dqn, not of this algo; pick one or drop it"
    config_file = _yaml_error(err)
    if config_file is not None:
        return config_file
    if _inside_hydras_composition(err):
        return (
            f"Hydra cannot compose the command line ({type(err).__name__} on a config group's value); a group "
            "(env=, algo=, network=, logger=, experiment=, ...) takes an option name, or a list of names "
            "(logger=[csv,tensorboard])"
        )
    if not isinstance(err, (HydraException, OmegaConfBaseException)) and not _HYDRA_VALUE_ERRORS.match(str(err)):
        return None
    text = str(err).strip().splitlines()
    line = text[0].split(" : Override(")[0] if text else type(err).__name__  # not Hydra's repr of the override
    if isinstance(err, (HydraException, OmegaConfBaseException)):
        cause = err.__cause__
        detail = str(cause).strip().splitlines()[0] if cause is not None and str(cause).strip() else ""
        if detail and detail not in line:
            line = f"{line}: {detail}"
    line = _LONG_QUOTED.sub(lambda m: f"'{short(m.group(1))}'", line)  # a value Hydra quotes whole
    line = _LONG_WORD.sub(lambda m: short(m.group(0)), line)  # an override it repeats, unquoted
    return f"{line}; see `unified-run --help` for the groups and keys"


_LONG_QUOTED = re.compile(f"'([^']{{{SHOWN_CHARS + 1},}})'")
_LONG_WORD = re.compile(f"\\S{{{SHOWN_CHARS + 1},}}")


def _fail(message: str, exit_code: int = 2):
    print(f"unified-run: error: {one_line_text(message)}", file=sys.stderr)
    sys.exit(exit_code)


class _HeldJobErrorLine:
    """sys.stderr, except that Hydra's "Error executing job with overrides: [...]" line (written as a
    sweep re-raises its first failed trial) is held back: dropped when that trial already printed its
    own line (TrialFailed), written out otherwise.

    Hydra 1.3 writes that line straight to sys.stderr (hydra.core.utils.JobReturn.return_value) and then raises: no
    callback, logging config or compose option reaches it, so a one-line error needs this wrapper around main()."""

    PREFIX = "Error executing job with overrides:"

    def __init__(self, stream):
        self._stream, self.held = stream, ""

    def write(self, text: str) -> int:
        if text.startswith(self.PREFIX):
            self.held += text
            return len(text)
        return self._stream.write(text)

    def __getattr__(self, name):
        return getattr(self._stream, name)


HELP_FLAGS = ("--help", "-h")


def _help_overrides(args: list[str]) -> Optional[list[str]]:
    """The overrides of `unified-run [OVERRIDES] --help`; None when it is no such command (or holds other flags)."""
    if not any(a in HELP_FLAGS for a in args):
        return None
    rest = [a for a in args if a not in HELP_FLAGS]
    return None if any(a.startswith("-") for a in rest) else rest


def _print_help(overrides: list[str]) -> None:
    """The page of Hydra's app help (conf/config.yaml hydra.help: header, groups, composed config, footer), put
    together here because Hydra's own copies the whole config repository once per group option (seconds);
    `--hydra-help` is still Hydra's."""
    from omegaconf import OmegaConf

    from unified.config.schemas import compose_config

    cfg = compose_config(overrides, return_hydra_config=True, registry_types=False)
    help_cfg = cfg.hydra.help
    conf = Path(CONF_DIR)
    groups = sorted(d.name for d in conf.iterdir() if d.is_dir() and d.name != "hydra")
    lines = [f"{g}: {', '.join(sorted(p.stem for p in (conf / g).glob('*.yaml')))}" for g in groups]
    shown = OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])
    print(
        f"{help_cfg.header.rstrip()}\n== Groups (pick one option each) ==\n"
        + "\n".join(lines)
        + f"\n\n== Config ==\n{OmegaConf.to_yaml(shown).rstrip()}\n\n{help_cfg.footer.rstrip()}"
    )


SLURM_LAUNCHERS = ("slurm", "submitit_slurm")


def _check_slurm(argv: list[str]) -> None:
    """hydra/launcher=slurm away from a SLURM cluster: one line before Hydra makes a sweep folder (submitit
    would raise at the first batch of trials, past the folder)."""
    import shutil

    chosen = [arg.split("=", 1)[1] for arg in argv if arg.startswith("hydra/launcher=")]
    if chosen and chosen[-1] in SLURM_LAUNCHERS and shutil.which("srun") is None:
        raise UserError(
            f"hydra/launcher={chosen[-1]} needs SLURM (no srun on PATH): run the sweep on the cluster's login node, "
            "or use hydra/launcher=submitit_local (here, in processes) or hydra/launcher=joblib"
        )


def main() -> None:
    # Let Hydra's errors reach us (instead of its multi-line report), to answer in one line.
    os.environ["HYDRA_FULL_ERROR"] = "1"
    stderr = sys.stderr = _HeldJobErrorLine(sys.stderr)
    try:
        help_overrides = _help_overrides(sys.argv[1:])
        if help_overrides is not None:
            _print_help(help_overrides)
            return
        _check_slurm(sys.argv[1:])
        from unified.fast import skip_hydra_mode_composition

        skip_hydra_mode_composition(sys.argv[1:], CONF_DIR)
        _task()
    except TrialFailed as err:  # a sweep's trial: its line is printed; the others ran to their end
        stderr.held = ""
        _remove_empty_sweep()
        sys.exit(err.exit_code)
    except UserError as err:
        _remove_empty_sweep()
        _fail(str(err), err.exit_code)
    except (HydraException, OmegaConfBaseException, yaml.YAMLError, ValueError, *COMPOSITION_CRASHES) as err:
        line = _one_line(err)
        if line is None:  # not a config mistake: a bug keeps its traceback
            raise
        _remove_empty_sweep()
        _fail(line)
    except KeyboardInterrupt:  # a second Ctrl-C, or one outside the training loop
        print(
            "unified-run: interrupted; continue from the last checkpoint with resume=true hydra.run.dir=RUN_DIR",
            file=sys.stderr,
        )
        sys.exit(130)
    finally:
        _release_sweep_lock()
        sys.stderr = stderr._stream
        if stderr.held:
            sys.stderr.write(stderr.held)


if __name__ == "__main__":
    main()
