"""Refusing bad input in one line, before any work starts, and stopping a run that went wrong.

- `check_ranges`: every numeric field of the composed config against the range its schema
  dataclass declares (unified.config.settings's `positive`, `at_least`, `unit_interval`, `between`,
  `finite` field metadata): the top-level `Config` and the config dataclass of the chosen env,
  algo and network option (found through their registries). nan and inf are refused unless a
  field allows them, integers above `MAX_INT` always.
- `validate`: every value resolves (an interpolation that fails is named, its value never shown), the
  env / algo / network options are set and registered, no key is unknown to its schema (`+algo.newkey=1`),
  those ranges, then the checks that span several fields (a target for train.stop_at_target, a policy for
  mode=eval, ...).
- `registry_typed`: what a run does with its config once it imports the registries (the cached schema
  description checked against them, the config validated and typed by their classes).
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
from omegaconf.errors import InterpolationValidationError, MissingMandatoryValue, OmegaConfBaseException

from unified.common.errors import SHOWN_CHARS, DiskFullError, UserError, short
from unified.common.locks import LOCK_FILE
from unified.config.schemas import COMPONENTS, check_cached_description, component_schemas, with_registry_types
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
                # an interpolation is shown as given: what it resolved to may be a secret (${oc.env:TOKEN})
                given = _given(cfg, f.key)
                shown = short(_show(given if _interpolates(given) else f.value))
                fix = "" if f.example is None else f"; pass e.g. {f.key}={short(_show(f.example))}"
                if f.is_list:
                    raise UserError(f"{f.key}={shown}: each value must be {problem}{fix}")
                raise UserError(f"{f.key}={shown} must be {problem}{fix}")


def _interpolates(given) -> bool:
    """Whether a value as given (a string, a list of them) holds an interpolation."""
    if isinstance(given, (list, tuple)):
        return any(_interpolates(item) for item in given)
    return isinstance(given, str) and "${" in given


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
    """Values the schema's types cannot rule out: every value resolves, the options chosen exist, no key is
    unknown, each field's range, then the fields that need each other; with `run_dir`, also that the run may
    write there (check_run_dir)."""
    check_resolves(cfg)
    check_components(cfg)
    check_known_keys(cfg)
    try:
        _check_values(cfg)
    except OmegaConfBaseException as err:  # a node the checks above did not reach
        raise UserError(_config_error(cfg, err)) from None
    if run_dir is not None:
        check_run_dir(run_dir)


def _check_values(cfg: DictConfig) -> None:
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


def registry_typed(cfg: DictConfig, overrides=()) -> DictConfig:
    """What a run does with its config once it has imported the registries, before anything is built: the
    cached description it was composed from checked against them (a differing one is rebuilt, said in one
    line, and `overrides` composed again: unified.config.schemas.check_cached_description), the config
    validated on their schemas, then typed by their own classes (with_registry_types)."""
    cfg = check_cached_description(cfg, overrides)
    validate(cfg)
    return with_registry_types(cfg)


# ---------------------------------------------------------------------------------------------- keys
def check_resolves(cfg: DictConfig) -> None:
    """Every value of `cfg` (Hydra's own node aside) resolves: a missing value or an interpolation that fails is
    one line naming the key and the interpolation as given, never the value it resolved to (`${oc.env:VAR}`
    may hold a secret)."""
    for key in cfg:
        if key == "hydra":
            continue
        try:
            node = cfg[key]
            if OmegaConf.is_config(node):
                OmegaConf.to_container(node, resolve=True, throw_on_missing=True)
        except OmegaConfBaseException as err:
            raise UserError(_config_error(cfg, err)) from None


_WANTED = {"Float": "a number", "Integer": "an integer", "Boolean": "true or false", "String": "a string"}


def _config_error(cfg: DictConfig, err: OmegaConfBaseException) -> str:
    """One line for an OmegaConf error met while reading `cfg`, naming its key."""
    key = getattr(err, "full_key", None) or ""
    given = _given(cfg, key) if key else None
    if isinstance(err, MissingMandatoryValue) and (given is None or str(given) == "???"):
        if key in COMPONENTS:
            return f"{key} is not set (did ~{key} remove it?); choose an option, e.g. {key}=NAME"
        return f"{key} has no value; pass {key}=VALUE"
    shown = f"{key}={short(given)}" if key and given is not None else (key or "a value of the config")
    if isinstance(err, InterpolationValidationError):
        kinds = re.search(r"of type '(\w+)' could not be converted to (\w+)", str(err))
        if kinds:
            wanted = _WANTED.get(kinds.group(2), f"a {kinds.group(2).lower()}")
            return f"{shown} gives a {kinds.group(1)}, but {key} must be {wanted}; pass the value itself"
        return f"{shown} gives a value of another type than {key}'s; pass the value itself"
    reason = short((str(err).strip().splitlines() or [type(err).__name__])[0], 2 * SHOWN_CHARS)
    if isinstance(given, str) and "${" in given:
        return f"{shown} cannot be resolved ({reason}); fix the interpolation or pass the value itself"
    return f"{shown}: {reason}; see `unified-run --help` for the groups and keys"


def _parent(cfg: DictConfig, key: str) -> Optional[DictConfig]:
    parent = key.rpartition(".")[0]
    if not parent:
        return cfg
    if "[" in parent:
        return None
    try:
        node = OmegaConf.select(cfg, parent, throw_on_resolution_failure=False, throw_on_missing=False)
    except OmegaConfBaseException:
        return None
    return node if isinstance(node, DictConfig) else None


def _given(cfg: DictConfig, key: str):
    """The value at `key` as given, interpolations unresolved (None when it cannot be read)."""
    parent, leaf = _parent(cfg, key), key.rpartition(".")[2]
    if parent is None or "[" in leaf:
        return None
    try:
        return OmegaConf.to_container(parent, resolve=False).get(leaf)
    except (OmegaConfBaseException, AttributeError):
        return None


def check_components(cfg: DictConfig) -> None:
    """env, algo and network are set, each to a registered option whose fields the node holds (setting
    algo.name=dqn on PPO's fields is refused: the option is chosen with algo=dqn)."""
    for group, (_, _, name_key) in COMPONENTS.items():
        node = cfg.get(group)
        if not isinstance(node, DictConfig):
            raise UserError(f"{group} is not set (did ~{group} remove it?); choose an option, e.g. {group}=NAME")
        options = component_schemas()[group]
        name = node.get(name_key)
        if not isinstance(name, str) or name not in options:
            raise UserError(
                f"{group}.{name_key}={short(name)} names no registered {group} ({', '.join(sorted(options))}); "
                f"choose the option with {group}=NAME rather than setting {group}.{name_key}"
            )
        typed = OmegaConf.get_type(node)
        if dataclasses.is_dataclass(typed) and typed.__name__ != options[name].__name__:
            raise UserError(
                f"{group}.{name_key}={name} does not fit the {typed.__name__} fields this {group} option holds; "
                f"choose the option with {group}=NAME rather than setting {group}.{name_key}"
            )


def check_known_keys(cfg: DictConfig) -> None:
    """No key of `cfg` is unknown to its schema: `+algo.newkey=1` (Hydra's `+` adds a key to any node) is one
    line naming the key, the option and a few of its fields, instead of an error once the run starts."""
    _known_keys(Config, cfg, "")


def _known_keys(schema: type, node: DictConfig, prefix: str) -> None:
    hints = _type_hints(schema)
    names = [f.name for f in dataclasses.fields(schema)]
    for key in node:
        if key in names or (not prefix and key == "hydra"):
            continue
        raise UserError(_unknown_key(f"{prefix}{key}", node, names))
    for name in names:
        if name not in node:
            continue
        sub = _component_schema(name, node) if not prefix and name in COMPONENTS else _dataclass(hints[name])
        child = node[name]
        if sub is not None and isinstance(child, DictConfig):
            _known_keys(sub, child, f"{prefix}{name}.")


def _unknown_key(key: str, node: DictConfig, names: list[str]) -> str:
    import difflib

    parent, _, leaf = key.rpartition(".")
    where = f"the {parent} keys" if parent else "the config's top-level keys"
    if parent in COMPONENTS:
        name = node.get(COMPONENTS[parent][2])
        where = f"the fields of {parent}={name}" if isinstance(name, str) else f"the {parent} option's fields"
    close = difflib.get_close_matches(leaf, names, n=1)
    hint = f"did you mean {parent + '.' if parent else ''}{close[0]}? " if close else ""
    listed = ", ".join(names[:6]) + (", ..." if len(names) > 6 else "")
    return f"{short(key)} is not one of {where}; {hint}they are {listed} (drop it and add --cfg job to see them all)"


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
