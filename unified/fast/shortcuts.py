"""Two start-up shortcuts over library internals (unified.fast.internals lists both), never applied on import.

- `return_tensors_at_once` (unified.fast.enable): `TensorDictBase.from_any`, which TorchRL's `spec.zero()` calls for
  every leaf while a collector is set up, asks whether a tensor is a pandas DataFrame (and an h5py File) before it
  hands the tensor back; the first such question imports pandas, a large share of a short run's start-up in a fresh
  process that otherwise never needs pandas. Here a tensor is handed back at once, as those checks end for it
  (scripts/bench_cli.py times a run both ways).
- `skip_hydra_mode_composition` (unified-run, before Hydra starts): Hydra 1.3 composes the whole config once only to
  read `hydra.mode` (the private `Hydra.get_mode`), then again to run. Unless the command line or a file of conf/
  sets hydra.mode, the answer is None and -m alone decides, as Hydra then does: that first composition is skipped.

This module imports neither torch nor Hydra until a shortcut is applied: unified-run's --help and config mistakes
answer before torch is imported.
"""

from __future__ import annotations

import re
from pathlib import Path

_STOCK: list = []  # tensordict's own from_any (the classmethod as it defines it), once the shortcut was applied


def _from_any(cls, obj, *args, **kwargs):
    import torch

    if type(obj) is torch.Tensor:  # exactly a tensor (never a DataFrame or an h5py File): from_any returns it unchanged
        return obj
    return _STOCK[0].__func__(cls, obj, *args, **kwargs)


def return_tensors_at_once() -> None:
    """Puts the shortcut in place (idempotent); `restore()` takes it out."""
    from tensordict.base import TensorDictBase

    if not _STOCK:
        _STOCK.append(TensorDictBase.__dict__["from_any"])
    TensorDictBase.from_any = classmethod(_from_any)


def restore() -> None:
    from tensordict.base import TensorDictBase

    if _STOCK:
        TensorDictBase.from_any = _STOCK[0]


def skip_hydra_mode_composition(argv: list[str], conf_dir: str) -> None:
    """Hydra.get_mode answers None at once, unless `argv` or a yaml file of `conf_dir` sets hydra.mode."""
    from hydra._internal.hydra import Hydra

    sets_mode = re.compile(r"^\s*mode:\s*(RUN|MULTIRUN)\b", re.MULTILINE)
    if any("hydra.mode" in arg for arg in argv) or any(
        sets_mode.search(p.read_text()) for p in Path(conf_dir).rglob("*.yaml")
    ):
        return
    Hydra.get_mode = lambda self, config_name, overrides: None
