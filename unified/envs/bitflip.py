"""Bit flipping (`env=bitflip env.bits=N`): the goal task of the HER paper, with SB3's BitFlippingEnv semantics.

The state is N bits drawn at random at each reset; the goal is all ones; an action flips one bit. Reward -1 per
step, 0 (and the episode ends, is_success) once the state is the goal; episodes are cut after N steps. Its dict
observation {observation, achieved_goal, desired_goal} (floats 0 / 1; the achieved goal is the state) and batched
`compute_reward` are the robotics adapter's (unified/envs/robotics.py), so DQN with `algo.her=true` learns it in
seconds where plain DQN, which almost never meets the goal at random, does not.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import gymnasium
import numpy as np
import torch
from torchrl.envs import EnvBase

from unified.config.settings import positive
from unified.envs.base import ENVS, EnvConfig

BITFLIP_ID = "unified/BitFlip-v0"


class BitFlipEnv(gymnasium.Env):
    """One copy: SB3's BitFlippingEnv (continuous=False, vector observations), its RNG the env's own np_random."""

    metadata = {"render_modes": []}

    def __init__(self, bits: int = 8):
        self.bits = bits
        vector = gymnasium.spaces.Box(0.0, 1.0, shape=(bits,), dtype=np.float32)
        self.observation_space = gymnasium.spaces.Dict(
            {"observation": vector, "achieved_goal": vector, "desired_goal": vector}
        )
        self.action_space = gymnasium.spaces.Discrete(bits)
        self.state = np.zeros(bits, dtype=np.float32)
        self.goal = np.ones(bits, dtype=np.float32)

    def _obs(self) -> dict:
        return {"observation": self.state.copy(), "achieved_goal": self.state.copy(), "desired_goal": self.goal.copy()}

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        self.state = self.np_random.integers(0, 2, self.bits).astype(np.float32)
        return self._obs(), {"is_success": False}

    def step(self, action):
        self.state[int(action)] = 1.0 - self.state[int(action)]
        reward = float(self.compute_reward(self.state, self.goal, {}))
        success = reward == 0.0
        return self._obs(), reward, success, False, {"is_success": success}

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray:
        """-1 where the achieved goal differs from the desired one in any bit, else 0 (batched over leading dims)."""
        return -(np.asarray(achieved_goal) != np.asarray(desired_goal)).any(-1).astype(np.float32)


@dataclass
class BitFlipConfig(EnvConfig):
    name: str = "bitflip"
    adapter: str = "bitflip"
    bits: int = positive(8, high=64)  # bits of the state and goal; episodes last at most this many steps
    achieved_goal: bool = False  # the policy also reads achieved_goal (here the state itself again)


def _register() -> None:
    if BITFLIP_ID not in gymnasium.registry:
        gymnasium.register(BITFLIP_ID, entry_point=BitFlipEnv)


@ENVS.register("bitflip", config=BitFlipConfig)
def build_bitflip(cfg: BitFlipConfig, num_envs: int, device: torch.device) -> EnvBase:
    from unified.envs.gym import make_vector_env
    from unified.envs.robotics import POLICY_KEYS, GoalVectorEnv

    _register()
    vec = make_vector_env(BITFLIP_ID, num_envs, {"bits": cfg.bits}, cfg.max_steps or cfg.bits)
    return GoalVectorEnv(vec, device, POLICY_KEYS if cfg.achieved_goal else POLICY_KEYS[:2])
