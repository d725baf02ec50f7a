"""A run folder as later commands read it: the run of a checkpoint.load (`checkpoint_run_folder`), its checkpoint
(`locate`: replays, reports) and its config.yaml on today's schemas (`load_run_config`, also what resume=true and
mode=eval / record compare against)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional, Sequence

import yaml
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from unified.common.errors import UserError

IGNORED_ON_RESUME = ("resume", "train", "progress", "checkpoint")  # may change when a run is continued
FREE_ON_RESUME = ("resume", "progress", "objective", "objective_direction", "trial")  # change nothing the run computes


def flat_config(cfg: DictConfig, leave_out: Sequence[str] = ()) -> dict:
    """The resolved config as flat dotted keys (algo.lr, env.name, ...) of plain YAML values, without the top-level
    keys `leave_out` (an empty mapping gives no key)."""
    data = yaml.safe_load(OmegaConf.to_yaml(cfg, resolve=True)) or {}
    flat: dict = {}

    def walk(node, prefix):
        for key, value in node.items():
            if not prefix and key in leave_out:
                continue
            if isinstance(value, dict):
                walk(value, f"{prefix}{key}.")
            else:
                flat[f"{prefix}{key}"] = value

    walk(data, "")
    return flat


def checkpoint_run_folder(load) -> Optional[Path]:
    """The run folder (one with config.yaml) of checkpoint.load: the folder itself, or the run of a checkpoint
    inside one."""
    path = Path(str(load)).expanduser()
    source = path.parent.parent if (path / "meta.json").is_file() else path
    return source if (source / "config.yaml").is_file() else None


def locate(source: str | Path) -> tuple[Path, Path]:
    """(run folder, checkpoint folder) of a run folder or a checkpoints/ckpt_* folder."""
    from unified.loop import checkpoint as ckpt

    path = Path(source).expanduser()
    fix = "pass a run folder (it holds config.yaml and checkpoints/) or one of its checkpoints/ckpt_* folders"
    if not path.exists():
        raise UserError(f"{source}: no such file or folder; {fix}")
    if not path.is_dir():
        raise UserError(f"{source} is a file; {fix}")
    run_dir = path.parent.parent if (path / "meta.json").is_file() else path
    if not (run_dir / "config.yaml").is_file():
        raise UserError(f"{run_dir} holds no config.yaml, so it is not a unified run; {fix}")
    if not (path / "meta.json").is_file() and not (run_dir / "checkpoints" / ckpt.LATEST).is_file():
        raise UserError(
            f"{run_dir} holds no checkpoint (checkpoints/latest is missing); "
            "train it first, or pass a checkpoints/ckpt_* folder"
        )
    return run_dir, ckpt.find_checkpoint(path)


def load_run_config(run_dir: Path) -> DictConfig:
    """The run's config.yaml on today's schemas (new fields get their defaults, types are checked)."""
    from unified.algorithms import ALGORITHMS
    from unified.common.safe_io import read_run_config
    from unified.config.settings import Config
    from unified.envs import ENVS
    from unified.networks import NETWORKS

    path = run_dir / "config.yaml"
    raw = read_run_config(path, fix="pass a run folder with an intact config.yaml")  # plain YAML only: no tag runs code
    if not isinstance(raw, DictConfig) or any(
        not isinstance(raw.get(k), DictConfig) for k in ("env", "algo", "network")
    ):
        raise UserError(
            f"{path} is not a unified run config (no env, algo and network sections); pass a folder unified-run wrote"
        )
    try:
        typed = {
            "env": OmegaConf.merge(OmegaConf.structured(ENVS[raw.env.adapter].config), raw.env),
            "algo": OmegaConf.merge(OmegaConf.structured(ALGORITHMS[raw.algo.name].config), raw.algo),
            "network": OmegaConf.merge(OmegaConf.structured(NETWORKS[raw.network.name].config), raw.network),
        }
        cfg = OmegaConf.merge(OmegaConf.structured(Config), {k: v for k, v in raw.items() if k not in typed})
        for key, value in typed.items():
            cfg[key] = value
    except (OmegaConfBaseException, TypeError, ValueError) as err:  # TypeError: e.g. a list where a name belongs
        line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise UserError(
            f"{path} does not fit this version of unified ({line}); replay it with the version that trained it"
        ) from None
    return cfg
