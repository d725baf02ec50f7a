"""What the benchmark scripts share: interleaved timing rounds and per-round ratios (medians)."""

from __future__ import annotations

import statistics
from typing import Callable


def interleaved(slice_of: Callable, members: list, repeats: int) -> list[list[float]]:
    """`slice_of(member)` for each member, `repeats` rounds, the order reversed every other round (a
    drift of the machine's load then biases no member); the slices of each member, round by round."""
    slices = [[0.0] * repeats for _ in members]
    for round_ in range(repeats):
        order = range(len(members)) if round_ % 2 == 0 else reversed(range(len(members)))
        for i in order:
            slices[i][round_] = slice_of(members[i])
    return slices


def ratio(slices: list[float], base: list[float]) -> float:
    """The median over rounds of slice / the baseline's slice of the same round: steadier than a
    ratio of medians when other work on the machine comes and goes."""
    return statistics.median(a / b for a, b in zip(slices, base))
