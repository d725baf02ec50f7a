"""gymnasium-robotics goal tasks (`env=robotics env.id=...`): PointMaze, AntMaze, Fetch, N copies per call.

These envs observe a dict {observation, achieved_goal, desired_goal}; it stays a dict: each entry is a
top-level TensorDict key of its own (float32, with its spec), as TorchRL's GymWrapper gives for a Dict
space. The policy reads `GoalVectorEnv.policy_keys` (observation, desired_goal, and achieved_goal
with `env.achieved_goal=true`), which `unified.envs.base.observation_keys` hands to the networks; every
key is collected and stored whatever the policy reads (hindsight relabelling needs achieved_goal).
"is_success" (bool [N, 1]) is the env's info["is_success"] (PointMaze / AntMaze: info["success"]) of
the step, the ending step's own when the copy was autoreset in it; it is no policy input.

`env.compute_reward(achieved_goal, desired_goal, info)`: the task's own batched reward on goals
(`unified.envs.base.goal_reward` finds it under any transforms), for hindsight relabelling.

gymnasium-robotics 1.4.2's Fetch and Hand tasks need mujoco < 3.12 (pyproject pins 3.11).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

import gymnasium
import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase
from torchrl.envs.libs.gym import _gym_to_torchrl_spec_transform

from unified.common.errors import UserError, one_line, short
from unified.envs.base import ENVS, EnvConfig
from unified.envs.gym import VectorGymEnv, make_vector_env

GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")  # what every goal env's dict holds
POLICY_KEYS = ("observation", "desired_goal", "achieved_goal")  # the policy's inputs, in this order
SUCCESS_KEY = "is_success"  # the step's success flag, as gymnasium-robotics' info names it
SUCCESS_INFO_KEYS = ("is_success", "success")  # Fetch / Hand tasks, then the mazes


@dataclass
class RoboticsConfig(EnvConfig):
    name: str = "robotics"
    adapter: str = "robotics"
    id: str = "PointMaze_UMaze-v3"  # a gymnasium-robotics id: PointMaze_*, AntMaze_*, Fetch*
    kwargs: dict[str, Any] = field(default_factory=dict)  # passed to gymnasium.make (e.g. continuing_task)
    achieved_goal: bool = False  # the policy also reads achieved_goal (mostly a copy of state in "observation")


def _register() -> None:
    import gymnasium_robotics

    gymnasium.register_envs(gymnasium_robotics)  # makes the ids known to gymnasium.make


def _success(info: dict, rows: int) -> np.ndarray:
    """The vector env's per-copy success flags in `info` (False where a copy reports none)."""
    for key in SUCCESS_INFO_KEYS:
        if key in info:
            return np.asarray(info[key]).astype(bool).reshape(rows)
    return np.zeros(rows, dtype=bool)


class GoalVectorEnv(VectorGymEnv):
    """A sync vector env of a goal task (SAME_STEP autoreset) with its dict observation kept as one
    TensorDict key per entry, and "is_success". Hand-written as VectorGymEnv is (GymWrapper reads every
    info key, spec found by a dummy rollout); VectorGymEnv's state and scene handlers take it as they are."""

    def __init__(self, vec: gymnasium.vector.VectorEnv, device: torch.device, policy_keys: tuple[str, ...]):
        EnvBase.__init__(self, device=device, batch_size=torch.Size([vec.num_envs]))
        self._env = vec
        n = vec.num_envs
        spaces = vec.single_observation_space
        self.policy_keys = tuple(policy_keys)  # the policy's inputs (unified.envs.base.observation_keys reads them)
        self.stored_keys = POLICY_KEYS  # every entry, as datasets record it (unified.envs.base.stored_observation_keys)
        entries = {
            key: Unbounded(shape=(n, *spaces[key].shape), dtype=torch.float32, device=device) for key in GOAL_KEYS
        }
        flag = Categorical(2, shape=(n, 1), dtype=torch.bool, device=device)
        entries[SUCCESS_KEY] = flag.clone()
        self.observation_spec = Composite(entries, shape=(n,), device=device)
        action = _gym_to_torchrl_spec_transform(
            vec.single_action_space, device=device, categorical_action_encoding=True
        )
        self.action_spec = action.expand(n, *action.shape)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=device)
        self.done_spec = Composite(
            done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=(n,), device=device
        )
        self._obs_dtype = torch.float32
        self._pending: Optional[dict] = None  # the step's observations, episodes begun inside it included

    def _observations(self, obs: dict) -> dict:
        return {key: self._tensor(obs[key], torch.float32) for key in GOAL_KEYS}

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").detach().cpu().numpy()
        obs, reward, terminated, truncated, info = self._env.step(action)
        done = terminated | truncated
        n = self.batch_size[0]
        success = _success(info, n)
        if done.any():
            self._pending = obs
            obs = {key: np.array(obs[key], copy=True) for key in GOAL_KEYS}
            final_obs, final_info = info["final_obs"], info.get("final_info", {})
            final_success = _success(final_info, n)
            for i in np.flatnonzero(done):
                for key in GOAL_KEYS:
                    obs[key][i] = final_obs[i][key] if isinstance(final_obs, np.ndarray) else final_obs[key][i]
                success[i] = final_success[i]
        return self._out(
            {
                **self._observations(obs),
                SUCCESS_KEY: self._tensor(success, torch.bool).view(n, 1),
                **self._step_flags(reward, terminated, truncated),
            }
        )

    def _reset(self, tensordict: Optional[TensorDictBase] = None, **kwargs) -> TensorDictBase:
        partial = tensordict is not None and "_reset" in tensordict.keys() and self._pending is not None
        obs, self._pending = (self._pending, None) if partial else (self._env.reset(**kwargs)[0], None)
        zeros = torch.zeros(self.batch_size[0], 1, dtype=torch.bool, device=self.device)
        return self._out(
            {
                **self._observations(obs),
                SUCCESS_KEY: zeros.clone(),
                "done": zeros,
                "terminated": zeros.clone(),
                "truncated": zeros.clone(),
            }
        )

    def compute_reward(self, achieved_goal, desired_goal, info: Optional[dict] = None) -> torch.Tensor:
        """The task's reward for goals `achieved_goal` / `desired_goal` ([..., goal dim], tensors or arrays),
        batched: gymnasium-robotics' own `compute_reward` of copy 0 (every copy's is the same function of
        the goals), as float32 [...] on this env's device."""
        achieved = np.asarray(torch.as_tensor(achieved_goal).detach().cpu(), dtype=np.float64)
        desired = np.asarray(torch.as_tensor(desired_goal).detach().cpu(), dtype=np.float64)
        reward = self._env.envs[0].unwrapped.compute_reward(achieved, desired, info if info is not None else {})
        return torch.as_tensor(np.asarray(reward), dtype=torch.float32, device=self.device)


@ENVS.register("robotics", config=RoboticsConfig)
def build_robotics(cfg: RoboticsConfig, num_envs: int, device: torch.device) -> EnvBase:
    _register()
    try:
        vec = make_vector_env(cfg.id, num_envs, cfg.kwargs, cfg.max_steps)
    except TypeError as err:  # an env.kwargs key the task's constructor does not take
        raise UserError(
            f"env.kwargs={short(dict(cfg.kwargs))} does not fit env.id={cfg.id} ({one_line(err, 120)}); "
            "pass only keyword arguments the task takes"
        ) from None
    spaces = vec.single_observation_space
    if not isinstance(spaces, gymnasium.spaces.Dict) or any(k not in spaces.spaces for k in GOAL_KEYS):
        vec.close()
        raise UserError(
            f"env.id={cfg.id} does not observe {list(GOAL_KEYS)}; "
            "the robotics adapter is for goal-conditioned tasks (PointMaze_*, AntMaze_*, Fetch*)"
        )
    policy_keys = POLICY_KEYS if cfg.achieved_goal else POLICY_KEYS[:2]
    return GoalVectorEnv(vec, device, policy_keys)
