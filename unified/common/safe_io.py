"""Reading the files a user may have been given (a run's config.yaml, its json files) as plain data.

Nothing read here runs as code: YAML goes through a `yaml.SafeLoader` (OmegaConf's own rules for
floats and duplicate keys, no `!!python/...` tags), JSON through `json`. Any damage is a
`UserError` naming the file and the fix, never a traceback. Checkpoints (unified.loop.checkpoint) and
datasets (unified.datasets) read their tensors with the same rule: `torch.load(weights_only=True)`
or raw arrays, never pickle.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from unified.common.errors import UserError, one_line

CONFIG_FIX = "pass a run folder with an intact config.yaml, as unified-run wrote it"


def _yaml_loader() -> type:
    """OmegaConf's YAML loader (what OmegaConf.load uses), refused unless it is a SafeLoader."""
    try:
        from omegaconf._utils import get_yaml_loader

        loader = get_yaml_loader()
    except (ImportError, AttributeError):  # pragma: no cover - another OmegaConf
        return yaml.SafeLoader
    return loader if isinstance(loader, type) and issubclass(loader, yaml.SafeLoader) else yaml.SafeLoader


def safe_yaml(text: str) -> Any:
    """Plain data (dicts, lists, strings, numbers, booleans, None) of a YAML document; yaml.YAMLError otherwise."""
    loader = _yaml_loader()(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def _yaml_reason(err: yaml.YAMLError) -> str:
    problem = getattr(err, "problem", None) or getattr(err, "context", None)
    mark = getattr(err, "problem_mark", None) or getattr(err, "context_mark", None)
    if problem:
        return one_line(f"{problem}{f', line {mark.line + 1}' if mark is not None else ''}")
    return type(err).__name__


def read_run_config(path: str | Path, fix: str = CONFIG_FIX) -> DictConfig:
    """A run's config.yaml as a DictConfig with every interpolation resolved, read without running
    code from the file; a missing, unreadable, tagged (`!!python/...`) or non-mapping file is a
    UserError naming the file and `fix`."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{path} is missing; {fix}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise UserError(f"{path} is unreadable ({type(err).__name__}); {fix}") from None
    try:
        data = safe_yaml(text)
    except yaml.YAMLError as err:
        raise UserError(f"{path} is not a plain YAML config ({_yaml_reason(err)}); {fix}") from None
    except RecursionError:
        raise UserError(f"{path} is nested too deeply to be a config; {fix}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise UserError(f"{path} holds a YAML {type(data).__name__}, not a mapping of config keys; {fix}")
    try:
        cfg = OmegaConf.create(data)
        OmegaConf.resolve(cfg)  # a broken ${...} is this file's damage, found here rather than at first use
    except (OmegaConfBaseException, ValueError, TypeError, KeyError, RecursionError) as err:
        line = one_line(str(err).strip().splitlines()[0]) if str(err).strip() else type(err).__name__
        raise UserError(f"{path} is not a valid config ({line}); {fix}") from None
    return cfg


def read_json(path: str | Path, fix: str) -> Any:
    """The plain data of a JSON file; missing, unreadable or malformed is a UserError naming it and `fix`."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{path} is missing; {fix}") from None
    except (OSError, ValueError, RecursionError) as err:  # ValueError: bad JSON or bytes that are not UTF-8
        raise UserError(f"{path} is unreadable ({type(err).__name__}); {fix}") from None
