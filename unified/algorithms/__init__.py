"""Algorithms, one file each; importing this package imports every module in it, and those that
register an algorithm (ALGORITHMS.register) add it. Shared modules (base, off_policy, imitation)
register nothing, which is fine."""

import importlib
import pkgutil

from unified.algorithms.base import ALGORITHMS, AlgoConfig, Algorithm

for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["ALGORITHMS", "AlgoConfig", "Algorithm"]
