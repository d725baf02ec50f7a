"""gymnasium-robotics goal tasks (`env=robotics env.id=...`): PointMaze, AntMaze, Fetch, N copies per call.

These envs observe a dict {observation, desired_goal, achieved_goal}; agents here read one
vector, so each copy's dict is flattened into observation ++ desired_goal (++ achieved_goal with
`env.achieved_goal=true`). The flattening runs per copy inside the sync vector env, so the
final observations that SAME_STEP autoreset hands TorchRL are flat vectors too. The vector env
and its GymWrapper are the gym adapter's (one process, all copies stepped in one call).

gymnasium-robotics 1.4.2's Fetch and Hand tasks need mujoco < 3.12 (pyproject pins 3.11).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium.wrappers import TransformObservation
from torchrl.envs import EnvBase

from unified.common.errors import UserError
from unified.envs.base import ENVS, EnvConfig
from unified.envs.gym import make_vector_env, wrap_vector_env

GOAL_KEYS = ("observation", "desired_goal", "achieved_goal")


@dataclass
class RoboticsConfig(EnvConfig):
    name: str = "robotics"
    adapter: str = "robotics"
    id: str = "PointMaze_UMaze-v3"  # a gymnasium-robotics id: PointMaze_*, AntMaze_*, Fetch*
    kwargs: dict[str, Any] = field(default_factory=dict)  # passed to gymnasium.make (e.g. continuing_task)
    achieved_goal: bool = False  # also append achieved_goal (mostly a copy of state already in "observation")


def _register() -> None:
    import gymnasium_robotics

    gymnasium.register_envs(gymnasium_robotics)  # makes the ids known to gymnasium.make


def flatten_goal(env: gymnasium.Env, keys: tuple[str, ...]) -> gymnasium.Env:
    """One copy's dict observation -> one float32 vector of `keys`, in that order."""
    spaces = env.observation_space
    if not isinstance(spaces, gymnasium.spaces.Dict) or any(k not in spaces.spaces for k in keys):
        raise UserError(
            f"env.id={env.spec.id if env.spec else env!r} does not observe {list(keys)}; "
            "the robotics adapter is for goal-conditioned tasks (PointMaze_*, AntMaze_*, Fetch*)"
        )
    dim = sum(int(np.prod(spaces[k].shape)) for k in keys)
    space = gymnasium.spaces.Box(-np.inf, np.inf, shape=(dim,), dtype=np.float32)
    return TransformObservation(
        env, lambda obs: np.concatenate([np.asarray(obs[k], dtype=np.float32).ravel() for k in keys]), space
    )


@ENVS.register("robotics", config=RoboticsConfig)
def build_robotics(cfg: RoboticsConfig, num_envs: int, device: torch.device) -> EnvBase:
    _register()
    keys = GOAL_KEYS if cfg.achieved_goal else GOAL_KEYS[:2]
    vec = make_vector_env(cfg.id, num_envs, cfg.kwargs, cfg.max_steps, wrappers=[partial(flatten_goal, keys=keys)])
    return wrap_vector_env(vec, device)
