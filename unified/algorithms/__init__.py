"""Algorithms, one file each; importing this package registers them all."""

import importlib
import pkgutil

from unified.algorithms.base import ALGORITHMS, AlgoConfig, Algorithm

# every module here but base registers one algorithm (ALGORITHMS.register) when imported
for _module in pkgutil.iter_modules(__path__):
    if _module.name != "base":
        importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["ALGORITHMS", "AlgoConfig", "Algorithm"]
