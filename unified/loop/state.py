"""Run state as plain tensors and numbers: what a checkpoint's state.pt holds, so that it loads with
torch.load(weights_only=True) and no code from the file runs."""

from __future__ import annotations

import random
from typing import Optional

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase


def tensordict_items(td: TensorDictBase) -> list:
    """A TensorDict's tensor leaves as [(key path, tensor)], on the CPU."""
    return [
        ([key] if isinstance(key, str) else list(key), value.detach().cpu())
        for key, value in td.items(True, True)
        if isinstance(value, torch.Tensor)
    ]


def tensordict_from_items(items: list, batch_size, device: Optional[torch.device] = None) -> TensorDict:
    """The inverse of tensordict_items."""
    out = TensorDict({}, batch_size=batch_size)
    for key, value in items:
        out.set(tuple(key), value if device is None else value.to(device))
    return out


def rng_states() -> dict:
    """The global RNG states of torch, numpy and Python's random."""
    name, keys, pos, has_gauss, cached = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "python": random.getstate(),
        "numpy": {
            "name": name,
            "keys": torch.from_numpy(keys.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached": float(cached),
        },
    }


def set_rng_states(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate(state["python"])
    s = state["numpy"]
    np.random.set_state((s["name"], s["keys"].numpy().astype(np.uint32), s["pos"], s["has_gauss"], s["cached"]))


def seed_everything(seed: int) -> None:
    """Seeds Python's, numpy's and torch's global generators (the envs are seeded on their own)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
