"""Refusing bad input in one line, before any work starts, and stopping a run that went wrong.

- `check_ranges`: every numeric field of the composed config against the range its schema
  dataclass declares (unified.config.settings's `positive`, `at_least`, `unit_interval`, `between`,
  `finite` field metadata): the top-level `Config` and the config dataclass of the chosen env,
  algo and network option (found through their registries). nan and inf are refused unless a
  field allows them, integers above `MAX_INT` always.
- `validate`: those ranges, then the checks that span several fields (a target for
  train.stop_at_target, a policy for mode=eval, ...).
- `check_run_dir`: a run writes only into a new or empty folder, or into its own earlier run.
- `stop_on_full_disk`: a full disk (or quota) while the run writes anything is one line (DiskFullError)
  naming the file and how to continue, instead of a traceback.
"""

from __future__ import annotations

import dataclasses
import errno
import functools
import math
import re
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Optional, Union

from omegaconf import DictConfig, OmegaConf

from unified.common.errors import DiskFullError, UserError
from unified.common.locks import LOCK_FILE
from unified.config.schemas import COMPONENTS, component_schemas
from unified.config.settings import MAX_INT, RANGE, Config, Range, missing_logger_engine

ANY_NUMBER = Range()


# ---------------------------------------------------------------------------------------------- ranges
@dataclasses.dataclass(frozen=True)
class NumericField:
    key: str  # dotted, as on the command line: algo.lr
    value: Any
    kind: type  # int or float
    is_list: bool  # list[int] / list[float]: the range holds for each item
    range: Range
    example: Any  # the schema's default (or the Range's example): what the error message suggests


def numeric_fields(cfg: DictConfig) -> Iterator[NumericField]:
    """Every numeric field of `cfg` with the range its schema declares (plain fields: any finite number)."""
    yield from _walk(Config, cfg, "")


def check_ranges(cfg: DictConfig) -> None:
    """Refuses, in one line naming the key and a value that works, any numeric value outside its range."""
    for f in numeric_fields(cfg):
        items = list(f.value) if f.is_list else [f.value]
        for item in items:
            problem = _problem(item, f.kind, f.range)
            if problem:
                shown = _show(f.value)
                fix = "" if f.example is None else f"; pass e.g. {f.key}={_show(f.example)}"
                if f.is_list:
                    raise UserError(f"{f.key}={shown}: each value must be {problem}{fix}")
                raise UserError(f"{f.key}={shown} must be {problem}{fix}")


def _problem(value, kind: type, rng: Range) -> str:
    """'' when `value` is fine, else what it must be ('positive (> 0)', 'a finite number', ...)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return "a number"
    what = rng.describe(integer=kind is int)
    if isinstance(value, float) and not math.isfinite(value) and not rng.nonfinite:
        return f"a finite number{', ' + what if what else ''}"
    if value not in rng:
        return what
    if kind is int and abs(value) > MAX_INT:
        return f"at most {MAX_INT}"
    return ""


def _walk(schema: type, node: DictConfig, prefix: str) -> Iterator[NumericField]:
    hints = _type_hints(schema)
    for f in dataclasses.fields(schema):
        if f.name not in node:  # a config.yaml written before the field existed
            continue
        key = f"{prefix}{f.name}"
        sub = _component_schema(f.name, node) if not prefix and f.name in COMPONENTS else _dataclass(hints[f.name])
        if sub is not None:
            child = node[f.name]
            if isinstance(child, DictConfig):
                yield from _walk(sub, child, key + ".")
            continue
        numeric = _numeric(hints[f.name])
        if numeric is None:
            continue
        value = node[f.name]
        if value is None:  # Optional: unset
            continue
        rng = f.metadata.get(RANGE, ANY_NUMBER)
        default = (
            f.default
            if f.default is not dataclasses.MISSING
            else (f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        )
        example = default if default is not None and not isinstance(default, str) else rng.example
        value = list(value) if numeric[1] and OmegaConf.is_list(value) else value
        yield NumericField(key, value, numeric[0], numeric[1], rng, example)


def _component_schema(group: str, node: DictConfig) -> Optional[type]:
    """The config dataclass of the option chosen for env / algo / network (unified.config.schemas)."""
    options = component_schemas()[group]
    name = OmegaConf.select(node, f"{group}.{COMPONENTS[group][2]}", default=None)
    if isinstance(name, str) and name in options:
        return options[name]
    typed = OmegaConf.get_type(node[group]) if OmegaConf.is_config(node[group]) else None
    return typed if typed is not None and dataclasses.is_dataclass(typed) else None


@functools.lru_cache(maxsize=None)
def _type_hints(schema: type) -> dict:
    return typing.get_type_hints(schema)


def _dataclass(hint) -> Optional[type]:
    return hint if isinstance(hint, type) and dataclasses.is_dataclass(hint) else None


def _numeric(hint) -> Optional[tuple[type, bool]]:
    """(int | float, is a list) for int, float, Optional[...] and list[...] hints; None otherwise (bool included)."""
    args = [a for a in typing.get_args(hint) if a is not type(None)] if typing.get_origin(hint) is Union else [hint]
    if len(args) != 1:
        return None
    hint, is_list = args[0], False
    if typing.get_origin(hint) in (list, tuple):
        items = typing.get_args(hint)
        if not items:
            return None
        hint, is_list = items[0], True
    return (hint, is_list) if hint in (int, float) else None


def _show(value) -> str:
    """A value as it would be typed in an override (lists without spaces)."""
    if isinstance(value, (list, tuple)) or OmegaConf.is_list(value):
        return "[" + ",".join(_show(v) for v in value) + "]"
    return str(value)


# ---------------------------------------------------------------------------------------------- the whole config
def validate(cfg: DictConfig, run_dir: Optional[Path] = None) -> None:
    """Values the schema's types cannot rule out: each field's range, then the fields that need
    each other; with `run_dir`, also that the run may write there (check_run_dir)."""
    check_ranges(cfg)
    replay_every = cfg.logger.replay_every
    if replay_every > 0 and not cfg.logger.rerun:
        raise UserError(
            f"logger.replay_every={replay_every} needs logger=rerun (0: no replays); "
            "pass logger=rerun logger.replay_every=FRAMES"
        )
    missing_engine = missing_logger_engine(cfg.logger)  # logger=wandb without wandb installed, ...
    if missing_engine:
        raise UserError(missing_engine)
    stop_at = cfg.train.stop_at_target
    if stop_at != "none" and cfg.metrics.target_return is None:
        raise UserError(
            f"train.stop_at_target={stop_at} needs a target: pass metrics.target_return=VALUE (e.g. 475 on CartPole-v1)"
        )
    if stop_at in ("eval", "both") and cfg.eval.every == 0:
        raise UserError("train.stop_at_target=eval needs evaluations: pass eval.every=FRAMES above 0")
    mode = cfg.mode
    if mode == "eval" and not cfg.checkpoint.load:
        raise UserError("mode=eval needs a policy: pass checkpoint.load=RUN_DIR_OR_CHECKPOINT")
    if mode == "record":
        if not cfg.checkpoint.load:
            raise UserError("mode=record needs a trained policy to record: pass checkpoint.load=RUN_DIR_OR_CHECKPOINT")
        if cfg.resume:
            raise UserError("mode=record writes a new dataset: drop resume=true and pass a new hydra.run.dir")
    if run_dir is not None:
        check_run_dir(run_dir)


# ---------------------------------------------------------------------------------------------- run folders
# Hydra's own output (hydra.output_subdir), written before the run starts; the lock of the process writing it
IGNORED_IN_RUN_DIR = (".hydra", LOCK_FILE)


def is_run_folder(path: Path) -> bool:
    """Whether `path` holds a unified run (or recording): the config.yaml unified writes, with its groups."""
    import yaml

    config = Path(path) / "config.yaml"
    try:
        data = yaml.safe_load(config.read_text(encoding="utf-8")) if config.is_file() else None
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return False
    return isinstance(data, dict) and {"env", "algo", "network"} <= set(data)


def check_run_dir(run_dir: Path, key: str = "hydra.run.dir", is_ours=is_run_folder) -> None:
    """A run writes into a new or empty folder, or into its own earlier run (which run_experiment then
    refuses or resumes): never into the filesystem root, a home folder, a file, or a folder holding
    anything else. `key`, `is_ours`: the same for a sweep's folder (hydra.sweep.dir, an earlier sweep)."""
    path = Path(run_dir).expanduser()
    resolved = path.resolve()
    if resolved == Path(resolved.anchor) or resolved == Path.home():
        raise UserError(
            f"{key}={run_dir} is {'the filesystem root' if resolved == Path(resolved.anchor) else 'your home folder'}; "
            f"pass a folder of the run's own, e.g. {key}=runs/NAME"
        )
    if not path.exists():
        return
    if not path.is_dir():
        raise UserError(f"{key}={run_dir} is a file, not a folder; pass a new folder, e.g. {key}={run_dir}_run")
    if is_ours(path):
        return
    for entry in path.iterdir():
        if entry.name not in IGNORED_IN_RUN_DIR and not entry.name.endswith(".log"):  # *.log: Hydra's job log
            raise UserError(
                f"{run_dir} already holds other files ({entry.name}, ...) and no unified "
                f"{'sweep' if 'sweep' in key else 'run'}; "
                f"pass a new or empty folder, e.g. {key}={Path(run_dir) / 'run'}"
            )


# ---------------------------------------------------------------------------------------------- full disk
DISK_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})


SHORT_WRITE = re.compile(r"\d+ requested and \d+ written")  # numpy's tofile on a full disk: an OSError without errno


def is_disk_full(err: BaseException) -> bool:
    if not isinstance(err, OSError):
        return False
    return err.errno in DISK_FULL_ERRNOS or (err.errno is None and bool(SHORT_WRITE.search(str(err))))


def disk_full_error(run_dir: Path, what: Optional[str] = None, resumable: bool = True) -> DiskFullError:
    """The one line for a full disk: what was being written and how to go on from there."""
    run_dir = Path(run_dir)
    what = what or f"into {run_dir}"
    if not resumable:  # mode=record: a dataset is written in one go
        return DiskFullError(f"disk full while writing {what}; free space, then record again into a new hydra.run.dir")
    if (run_dir / "config.yaml").is_file():
        return DiskFullError(
            f"disk full while writing {what}; free space, then continue with resume=true hydra.run.dir={run_dir}"
        )
    return DiskFullError(f"disk full while writing {what}; free space, then run the command again")


def stop_on_full_disk(run: typing.Callable) -> typing.Callable:
    """Wraps run_experiment(cfg, run_dir, ...): an OSError ENOSPC / EDQUOT from any write of the run
    becomes a DiskFullError naming the file; half-written temporary files (.NAME.tmp) are removed
    (checkpoints clean up their own: the previous one stays whole)."""

    @functools.wraps(run)
    def wrapper(cfg, run_dir, *args, **kwargs):
        try:
            return run(cfg, run_dir, *args, **kwargs)
        except OSError as err:
            if not is_disk_full(err):
                raise
            for tmp in Path(run_dir).glob(".*.tmp*"):
                if tmp.is_file():
                    tmp.unlink(missing_ok=True)
            resumable = cfg.mode != "record"
            raise disk_full_error(run_dir, err.filename and str(err.filename), resumable) from None

    return wrapper
