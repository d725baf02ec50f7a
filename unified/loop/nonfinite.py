"""Stopping a run that went wrong: after each update, a nan or inf loss or parameter stops the run
(NonFiniteError, exit 3) before a checkpoint of the bad state is written."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import torch

from unified.common.errors import NonFiniteError

# run_experiment adds what the run folder keeps (its last good checkpoint, or that none was written yet)
NON_FINITE_FIX = "lower algo.lr or clip gradients with algo.max_grad_norm, then start a new run"


def check_finite(scalars: Mapping[str, Any], modules: Mapping[str, torch.nn.Module], frames: int) -> None:
    """Raises NonFiniteError when a parameter of `modules` or a logged scalar (a loss, a gradient norm)
    became non-finite: called after each update, before anything of that state is logged or checkpointed.
    A nan scalar alone is an update that learned nothing (A2C and REINFORCE log nan then); a nan loss
    that was learned from leaves nan parameters, and the message then names that loss."""
    values = {
        key: float(value) if isinstance(value, torch.Tensor) and value.numel() == 1 else value
        for key, value in scalars.items()
    }
    bad = [key for key, value in values.items() if isinstance(value, float) and not math.isfinite(value)]
    for key in bad:
        if math.isinf(values[key]):
            raise NonFiniteError(f"{key} became {values[key]} at frame {frames}; {NON_FINITE_FIX}")
    params = {name: [p for p in module.parameters() if p.is_floating_point()] for name, module in modules.items()}
    if _all_finite([p for ps in params.values() for p in ps]):
        return
    for name, ps in params.items():
        problem = (
            "nan" if any(bool(p.isnan().any()) for p in ps) else "inf" if any(bool(p.isinf().any()) for p in ps) else ""
        )
        if problem:
            what = f"{bad[0]} became nan" if bad else f"a parameter of {name} became {problem}"
            raise NonFiniteError(f"{what} at frame {frames}; {NON_FINITE_FIX}")


@torch.no_grad()
def _all_finite(params: list[torch.Tensor]) -> bool:
    """The cheap test: every tensor's 2-norm, all in one fused kernel (on CPU much cheaper than testing each
    entry or taking the max-norm). A norm is also inf for finite entries above ~1e19, so False asks for
    the entry-by-entry check, not an error."""
    return not params or bool(torch.isfinite(torch.stack(torch._foreach_norm(params))).all())
