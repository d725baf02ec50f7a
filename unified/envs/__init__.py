"""Env adapters, one file per family; importing this package registers them all."""

import importlib
import pkgutil

from unified.envs.base import ENVS, EnvConfig, is_pixel_env, make_env

# every module here imports when the package does: the families register their adapters
# (ENVS.register), gym.py its GymWrapper handlers; base and gymnasium_api register none
for _module in pkgutil.iter_modules(__path__):
    importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["ENVS", "EnvConfig", "make_env", "is_pixel_env"]
