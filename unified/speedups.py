"""A measured work-around for a per-call cost in tensordict 0.14.3 (written by hand: no library
option does it).

`TensorDictModule` passes every output tensor through `TensorDict.from_any`, which, for a plain
tensor, ends by calling `importlib.util.find_spec("pandas")`; without pandas installed that walks
sys.path on every call (~40 us each, several per policy step: ~35% of a CartPole policy's
forward). A plain tensor comes back unchanged from `from_any` anyway, so we return it at once.
Measured by scripts/bench_cartpole.py (collector frames/s).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

_original_from_any = TensorDictBase.from_any.__func__


def _from_any(cls, obj, *args, **kwargs):
    if isinstance(obj, torch.Tensor):  # a tensor (or subclass): from_any would return it as it is
        return obj
    return _original_from_any(cls, obj, *args, **kwargs)


def apply() -> None:
    if getattr(TensorDictBase.from_any, "__func__", None) is not _from_any:
        TensorDictBase.from_any = classmethod(_from_any)
        if "from_any" in TensorDict.__dict__:  # only if the subclass overrides it
            TensorDict.from_any = classmethod(_from_any)
