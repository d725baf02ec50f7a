"""CartPole as batched torch operations: N independent carts stepped in one call.

Why not gymnasium's CartPole through TorchRL's GymEnv: that path pays TorchRL's per-step
machinery (spec checks, TensorDicts) on every step, many times the raw env's own step time on 2
cores. Here the whole batch steps with a handful of tensor ops, on CPU or GPU. The dynamics are
gymnasium's CartPole-v1 line for line (Euler integration, tau 0.02, thresholds 2.4 m and 12
degrees), checked against gymnasium in tests/envs/test_envs_cartpole.py.

`end_penalty` and `max_steps=200` give the thesis's protocol (section 4.2, `env=cartpole_seed`):
+1 per step and -50 when an episode ends, so a perfect 1000-step window scores 5 * 150 = 750.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from unified.config.settings import finite, positive
from unified.envs.base import ENVS, CartPoleSceneSpec, EnvConfig, load_tensors_state, tensors_state


@dataclass
class CartPoleConfig(EnvConfig):
    adapter: str = "cartpole"
    max_steps: Optional[int] = positive(500)  # CartPole-v1's limit; the thesis protocol uses 200
    end_penalty: float = finite(0.0)  # added to the reward of the step that ends an episode (thesis: -50)


class CartPoleEnv(EnvBase):
    """gymnasium CartPole-v1 dynamics, batch_size [num_envs], action 0 (push left) / 1 (right)."""

    gravity, masscart, masspole, length, force_mag, tau = 9.8, 1.0, 0.1, 0.5, 10.0, 0.02
    theta_threshold = 12 * 2 * math.pi / 360
    x_threshold = 2.4
    _has_dynamic_specs = False
    observation_names = ("x", "x_dot", "theta", "theta_dot")  # replays' names (unified.envs.base.replay_names)
    action_names = ("left", "right")

    def __init__(self, num_envs: int = 1, max_steps: Optional[int] = 500, end_penalty: float = 0.0, device="cpu"):
        super().__init__(batch_size=torch.Size([num_envs]), device=device)
        self.num_envs, self.max_steps, self.end_penalty = num_envs, max_steps, end_penalty
        self.total_mass = self.masspole + self.masscart
        self.polemass_length = self.masspole * self.length
        high = torch.tensor(
            [
                self.x_threshold * 2,
                torch.finfo(torch.float32).max,
                self.theta_threshold * 2,
                torch.finfo(torch.float32).max,
            ]
        )
        self.observation_spec = Composite(
            observation=Bounded(
                -high.expand(num_envs, 4), high.expand(num_envs, 4), shape=(num_envs, 4), device=device
            ),
            shape=(num_envs,),
        )
        self.action_spec = Categorical(2, shape=(num_envs,), device=device)
        self.reward_spec = Unbounded(shape=(num_envs, 1), device=device)
        flag = Categorical(2, shape=(num_envs, 1), dtype=torch.bool, device=device)
        self.done_spec = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=(num_envs,))
        self._state = torch.zeros(num_envs, 4, device=device)
        self._steps = torch.zeros(num_envs, dtype=torch.long, device=device)
        # on the CPU the physics runs in numpy on views of the same memory: at training's small N, torch's per-op
        # dispatch dominates
        self._numpy = torch.device(device).type == "cpu"
        self.rng = torch.Generator(device=device)

    @property
    def state(self) -> torch.Tensor:
        """[num_envs, 4]: x, x_dot, theta, theta_dot."""
        return self._state

    @state.setter
    def state(self, value: torch.Tensor) -> None:
        self._state.copy_(value)  # in place: the numpy views stay valid

    def _set_seed(self, seed: Optional[int]) -> None:
        self.rng.manual_seed(int(seed) if seed is not None else torch.seed())

    def replay_scene(self) -> CartPoleSceneSpec:
        """Copy 0's cart and pole, for replays (unified.envs.base.scene_spec)."""
        return CartPoleSceneSpec(lambda: self.state[0, [0, 2]].tolist(), self.length, self.x_threshold)

    def sim_state(self) -> dict:
        """The carts, step counters and generator (unified.envs.base.env_state)."""
        return {**tensors_state(self, ("_state", "_steps")), "rng": self.rng.get_state()}

    def load_sim_state(self, state: dict) -> None:
        load_tensors_state(self, state, ("_state", "_steps"))
        self.rng.set_state(state["rng"])

    def _reset(self, tensordict: Optional[TensorDictBase]) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        fresh = torch.rand(self.num_envs, 4, generator=self.rng, device=self.device) * 0.1 - 0.05
        if reset is None:
            self._state.copy_(fresh)
            self._steps.zero_()
        else:
            mask = reset.reshape(self.num_envs)
            self._state.copy_(torch.where(mask.unsqueeze(-1), fresh, self._state))
            self._steps.masked_fill_(mask, 0)
        done = torch.zeros(self.num_envs, 1, dtype=torch.bool, device=self.device)
        return TensorDict(
            {"observation": self._state.clone(), "done": done, "terminated": done.clone(), "truncated": done.clone()},
            batch_size=self.batch_size,
            device=self.device,  # built on the env's device: saves EnvBase a cast per call
        )

    def _physics(self, xp, state, steps, action):
        """One Euler step of gymnasium's CartPole-v1 for all envs, in place; xp is numpy or torch."""
        x, x_dot, theta, theta_dot = state[:, 0], state[:, 1], state[:, 2], state[:, 3]
        force = xp.where(action == 1, self.force_mag, -self.force_mag)
        costheta, sintheta = xp.cos(theta), xp.sin(theta)
        temp = (force + self.polemass_length * theta_dot**2 * sintheta) / self.total_mass
        thetaacc = (self.gravity * sintheta - costheta * temp) / (
            self.length * (4.0 / 3.0 - self.masspole * costheta**2 / self.total_mass)
        )
        xacc = temp - self.polemass_length * thetaacc * costheta / self.total_mass
        x, x_dot = x + self.tau * x_dot, x_dot + self.tau * xacc
        theta, theta_dot = theta + self.tau * theta_dot, theta_dot + self.tau * thetaacc
        state[:] = xp.stack([x, x_dot, theta, theta_dot], -1)
        steps += 1
        terminated = (xp.abs(x) > self.x_threshold) | (xp.abs(theta) > self.theta_threshold)
        truncated = ~terminated & (steps >= self.max_steps) if self.max_steps else terminated & False
        done = terminated | truncated
        reward = xp.where(done, 1.0 + self.end_penalty, 1.0)
        return state.copy() if xp is np else state.clone(), reward, done, terminated, truncated

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").reshape(self.num_envs)
        if self._numpy:
            out = self._physics(np, self._state.numpy(), self._steps.numpy(), action.numpy())
            obs, reward, done, terminated, truncated = (torch.from_numpy(np.asarray(a)) for a in out)
            reward = reward.float()
        else:
            obs, reward, done, terminated, truncated = self._physics(torch, self._state, self._steps, action)
        return TensorDict(
            {
                "observation": obs,
                "reward": reward.unsqueeze(-1),
                "done": done.unsqueeze(-1),
                "terminated": terminated.unsqueeze(-1),
                "truncated": truncated.unsqueeze(-1),
            },
            batch_size=self.batch_size,
            device=self.device,
        )


@ENVS.register("cartpole", config=CartPoleConfig)
def build_cartpole(cfg: CartPoleConfig, num_envs: int, device: torch.device) -> EnvBase:
    return CartPoleEnv(num_envs, max_steps=cfg.max_steps, end_penalty=cfg.end_penalty, device=device)
