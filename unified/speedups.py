"""A process-wide shortcut in tensordict (written by hand: no library option does it), installed by
`unified.launch.run_experiment` when `fast=true` and removed when `fast=false`; importing unified
changes nothing.

`TensorDictModule` passes every output tensor through `TensorDictBase.from_any`. For a plain tensor
that ends, after all its type tests, by calling `importlib.util.find_spec("pandas")`, which walks
sys.path on each call when pandas is not installed, several times per policy step; the tensor then
comes back unchanged. The shortcut returns a tensor at once and leaves every other input to the
original. Its cost is measured by scripts/bench_cartpole.py (docs/performance.md).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

_original_from_any = TensorDictBase.from_any.__func__
_original_subclass = TensorDict.__dict__.get("from_any")  # only if the subclass overrides it


def _from_any(cls, obj, *args, **kwargs):
    if isinstance(obj, torch.Tensor):  # a tensor (or subclass): from_any would return it as it is
        return obj
    return _original_from_any(cls, obj, *args, **kwargs)


def enabled() -> bool:
    return getattr(TensorDictBase.from_any, "__func__", None) is _from_any


def set_enabled(on: bool) -> None:
    """Installs the shortcut (on) or puts tensordict's own method back (off); idempotent."""
    if on:
        TensorDictBase.from_any = classmethod(_from_any)
        if _original_subclass is not None:
            TensorDict.from_any = classmethod(_from_any)
    else:
        TensorDictBase.from_any = classmethod(_original_from_any)
        if _original_subclass is not None:
            TensorDict.from_any = _original_subclass
