"""What every env adapter shares: its config fields and the transforms applied on top of it.

An adapter is a function `build(cfg, num_envs, device) -> EnvBase` registered in `ENVS` with its
config dataclass (a subclass of `EnvConfig`). The batch size of the returned env is `[num_envs]`
(observations live under the key "observation": a float vector, or a uint8 image [C, H, W]).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import torch
from omegaconf import MISSING, DictConfig, OmegaConf
from torchrl.envs import CatFrames, EnvBase, TransformedEnv

from unified.registry import Registry

EnvBuilder = Callable[["EnvConfig", int, torch.device], EnvBase]
ENVS: Registry[EnvBuilder] = Registry("env")


@dataclass
class EnvConfig:
    name: str = MISSING  # the option's name, shown in run folders and tables
    adapter: str = MISSING  # the env family that builds it (a key of ENVS)
    num_envs: int = 8  # independent envs stepped together in one call (training)
    eval_num_envs: int = 1  # envs in the evaluation rollout (thesis: one)
    frame_stack: int = 1  # observations stacked along the feature (vector) or channel (image) axis
    max_steps: Optional[int] = None  # episode step limit; None keeps the env's own


def make_env(cfg: EnvConfig, num_envs: int, device: torch.device, seed: int) -> EnvBase:
    """Builds the env of `cfg` with `num_envs` copies, frame stacking applied, seeded."""
    if isinstance(cfg, DictConfig) and OmegaConf.get_type(cfg) not in (dict, None):
        # the schema's dataclass itself: envs read their config on every step, and a DictConfig's
        # attribute access costs ~30 us (measured 0.2 ms of each BallBalance step before this)
        cfg = OmegaConf.to_object(cfg)
    env = ENVS[cfg.adapter].target(cfg, num_envs, device)
    if cfg.frame_stack > 1:
        is_image = len(env.observation_spec["observation"].shape) - len(env.batch_size) == 3
        env = TransformedEnv(env, CatFrames(N=cfg.frame_stack, dim=-3 if is_image else -1, in_keys=["observation"]))
    env.set_seed(seed)
    return env


def is_pixel_env(env: EnvBase) -> bool:
    return len(env.observation_spec["observation"].shape) - len(env.batch_size) == 3
