"""Env adapters, one file per family; importing this package registers them all."""

from unified.envs.base import ENVS, EnvConfig, is_pixel_env, make_env
from unified.envs import ballbalance, cartpole, catch, dmc, driving, gym, gymnasium_api, robotics  # noqa: F401  (registers each family)

__all__ = ["ENVS", "EnvConfig", "make_env", "is_pixel_env"]
