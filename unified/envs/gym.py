"""Any gymnasium env id (`env=gym env.id=...`), several copies stepped in one call.

TorchRL's default GymEnv path pays a large per-step cost (TRAPS.md: 28x raw on CartPole); one
`gymnasium.make_vec(..., vectorization_mode="sync")` under `GymWrapper` amortises it over all
copies without a process per env (processes are slower than one on 2 cores). TorchRL needs the
SAME_STEP autoreset mode.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import gymnasium
import torch
from torchrl.envs import EnvBase, GymWrapper

from unified.envs.base import ENVS, EnvConfig
from unified.errors import UserError


@dataclass
class GymConfig(EnvConfig):
    name: str = "gym"
    adapter: str = "gym"
    id: str = "CartPole-v1"  # any registered gymnasium id
    kwargs: dict[str, Any] = field(default_factory=dict)  # passed to gymnasium.make


@ENVS.register("gym", config=GymConfig)
def build_gym(cfg: GymConfig, num_envs: int, device: torch.device) -> EnvBase:
    kwargs = dict(cfg.kwargs)
    if cfg.max_steps is not None:
        kwargs["max_episode_steps"] = cfg.max_steps
    try:
        vec = gymnasium.make_vec(
            cfg.id,
            num_envs=num_envs,
            vectorization_mode="sync",
            vector_kwargs={"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP},
            **kwargs,
        )
    except gymnasium.error.Error as err:
        raise UserError(f"env.id={cfg.id!r}: {err}; pass a registered gymnasium id") from None
    return GymWrapper(vec, categorical_action_encoding=True, device=device)
