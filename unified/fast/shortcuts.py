"""A shortcut over one tensordict internal, applied by the entry point (`unified-run`, when fast=true), never
on import.

`TensorDictBase.from_any`, which TorchRL's `spec.zero()` calls for every leaf while a collector is set up,
asks whether a tensor is a pandas DataFrame (and an h5py File) before it hands the tensor back; the first
such question imports pandas, a large share of a short run's start-up in a fresh process that otherwise
never needs pandas. Here a tensor is handed back at once, as those checks end for it (scripts/bench_cli.py
times a run both ways)."""

from __future__ import annotations

import torch
from tensordict.base import TensorDictBase

_STOCK = TensorDictBase.__dict__["from_any"]  # the classmethod as tensordict defines it


def _from_any(cls, obj, *args, **kwargs):
    if type(obj) is torch.Tensor:  # exactly a tensor (never a DataFrame or an h5py File): from_any returns it unchanged
        return obj
    return _STOCK.__func__(cls, obj, *args, **kwargs)


def return_tensors_at_once() -> None:
    """Puts the shortcut in place (idempotent); `restore()` takes it out."""
    TensorDictBase.from_any = classmethod(_from_any)


def restore() -> None:
    TensorDictBase.from_any = _STOCK
