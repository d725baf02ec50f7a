"""The gymnasium form of our native batched envs: `gymnasium.make("unified/Catch-v0")`.

Why: the native envs (Catch and Driving, thesis sections 4.3 and 4.6, and the torch CartPole)
are TorchRL `EnvBase`s that step N copies in one call. Tools outside the platform (gymnasium's
env checker, other libraries' training loops, Minari recorders, a person playing the env) speak
gymnasium's single-env API instead; `UnifiedGymEnv` gives them any adapter of the `ENVS`
registry built with num_envs=1:

- observation_space / action_space come from the TorchRL specs (Bounded/Unbounded -> Box,
  Categorical -> Discrete, or MultiDiscrete when it has a shape);
- `reset(seed=...)` seeds the native env (an unseeded first reset draws a seed from gymnasium's
  own generator, so unseeded runs differ); `step` returns (observation as numpy, reward float,
  terminated, truncated, {});
- render_mode="rgb_array": `render()` returns an HxWx3 uint8 image from the native env's
  `render(env_index)`; the torch CartPole has none, so a drawing of cart and pole is made here.
- keyword arguments of `gymnasium.make` are fields of the adapter's config dataclass, e.g.
  `gymnasium.make("unified/Catch-v0", size=40)`. `frame_stack` is not applied here: stack with
  `gymnasium.wrappers.FrameStackObservation` where wanted.

Importing `unified.envs` registers the ids in `GYMNASIUM_IDS`. "unified/BallBalance-v0" names
the adapter "ballbalance" (unified/envs/ballbalance.py, written separately); it is looked up in
the registry, imported on first use if need be, only when the env is made.
"""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any, Callable, Optional

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, TensorSpec, Unbounded
from torchrl.envs import EnvBase

from unified.common.errors import UserError
from unified.envs.base import ENVS
from unified.envs.cartpole import CartPoleEnv

GYMNASIUM_IDS = {
    "unified/Catch-v0": "catch",
    "unified/Driving-v0": "driving",
    "unified/CartPole-v0": "cartpole",
    "unified/BallBalance-v0": "ballbalance",
}


def adapter_available(adapter: str) -> bool:
    """Whether `adapter` is registered, importing unified/envs/<adapter>.py if it exists but is not yet."""
    if adapter not in ENVS:
        try:
            importlib.import_module(f"unified.envs.{adapter}")
        except ModuleNotFoundError as err:
            if err.name != f"unified.envs.{adapter}":
                raise  # the module exists but something it imports does not
    return adapter in ENVS


def spec_to_space(spec: TensorSpec) -> spaces.Space:
    """An unbatched TorchRL spec as a gymnasium space."""
    dtype = torch.empty((), dtype=spec.dtype).numpy().dtype
    if isinstance(spec, Categorical):
        n = int(spec.space.n)
        return spaces.Discrete(n) if spec.shape == () else spaces.MultiDiscrete(np.full(tuple(spec.shape), n))
    if isinstance(spec, Bounded):
        return spaces.Box(
            spec.space.low.cpu().numpy(), spec.space.high.cpu().numpy(), shape=tuple(spec.shape), dtype=dtype
        )
    if isinstance(spec, Unbounded):
        return spaces.Box(-np.inf, np.inf, shape=tuple(spec.shape), dtype=dtype)
    raise UserError(
        f"no gymnasium space for a {type(spec).__name__} spec; "
        "the gymnasium form supports Bounded, Unbounded and Categorical"
    )


def render_cartpole(env: CartPoleEnv, env_index: int = 0) -> np.ndarray:
    """A 200x300x3 picture of cart and pole (the torch CartPole has no renderer of its own)."""
    height, width, scale = 200, 300, 300 / (2 * env.x_threshold)  # pixels per metre
    x, _, theta, _ = env.state[env_index].tolist()
    image = np.full((height, width, 3), 255, dtype=np.uint8)
    track = 150
    image[track, :] = 0
    cx = width / 2 + x * scale
    rows, cols = np.mgrid[0:height, 0:width]
    cart = (np.abs(cols - cx) <= 25) & (rows >= track - 15) & (rows <= track + 15)
    image[cart] = (40, 40, 40)
    # the pole: pixels within 4 px of the segment from the axle to the tip
    ax, ay = cx, track - 10.0
    tx, ty = ax + 2 * env.length * scale * np.sin(theta), ay - 2 * env.length * scale * np.cos(theta)
    dx, dy = tx - ax, ty - ay
    t = np.clip(((cols - ax) * dx + (rows - ay) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
    pole = (cols - ax - t * dx) ** 2 + (rows - ay - t * dy) ** 2 <= 16
    image[pole] = (200, 130, 70)
    return image


# Renderers for native envs that lack a `render(env_index)` method of their own.
FALLBACK_RENDERERS: dict[type, Callable[[Any, int], np.ndarray]] = {CartPoleEnv: render_cartpole}


def native_renderer(env: EnvBase) -> Optional[Callable[[int], np.ndarray]]:
    if callable(getattr(env, "render", None)):
        return env.render
    for cls, renderer in FALLBACK_RENDERERS.items():
        if isinstance(env, cls):
            return lambda env_index=0: renderer(env, env_index)
    return None


class UnifiedGymEnv(gymnasium.Env):
    """One copy of a native adapter's env behind gymnasium's API (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, adapter: str, render_mode: Optional[str] = None, device: str = "cpu", **config: Any):
        if not adapter_available(adapter):
            raise UserError(
                f"env adapter {adapter!r} is not registered (no unified/envs/{adapter}.py); known: {', '.join(ENVS)}"
            )
        entry = ENVS[adapter]
        fields = {f.name for f in dataclasses.fields(entry.config)}
        unknown = sorted(set(config) - fields)
        if unknown:
            raise UserError(f"{adapter}: unknown config field(s) {unknown}; fields: {', '.join(sorted(fields))}")
        self.config = entry.config(**{"name": adapter, **config})
        self.native: EnvBase = entry.target(self.config, 1, torch.device(device))
        self._renderer = native_renderer(self.native)
        # an env that cannot draw itself declares no render mode (check_env reads this); replays
        # play at the env's own pace where it has one (Driving's dt, CartPole's tau)
        step_seconds = getattr(self.config, "dt", None) or getattr(self.native, "tau", None)
        self.metadata = {
            **type(self).metadata,
            "render_modes": ["rgb_array"] if self._renderer else [],
            "render_fps": round(1 / step_seconds) if step_seconds else type(self).metadata["render_fps"],
        }
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise UserError(
                f"{adapter}: render_mode={render_mode!r} is not supported; "
                f"use one of {self.metadata['render_modes']} or None"
            )
        self.render_mode = render_mode
        self.observation_space = spec_to_space(self.native.observation_spec_unbatched["observation"])
        self.action_space = spec_to_space(self.native.action_spec_unbatched)
        self._seeded = False

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if seed is not None:
            self.native.set_seed(int(seed))
        elif not self._seeded:  # first reset without a seed: a random one, not the generator's default
            self.native.set_seed(int(self.np_random.integers(2**31 - 1)))
        self._seeded = True
        out = self.native.reset()
        return self._observation(out), {}

    def step(self, action):
        spec = self.native.action_spec
        act = torch.as_tensor(np.asarray(action), dtype=spec.dtype, device=self.native.device).reshape(spec.shape)
        out = self.native.step(
            TensorDict({"action": act}, batch_size=self.native.batch_size, device=self.native.device)
        )["next"]
        return (
            self._observation(out),
            float(out["reward"].item()),
            bool(out["terminated"].item()),
            bool(out["truncated"].item()),
            {},
        )

    def render(self) -> Optional[np.ndarray]:
        if self.render_mode != "rgb_array":
            return None
        return self._renderer(0)

    @staticmethod
    def _observation(td) -> np.ndarray:
        return td["observation"][0].cpu().numpy().copy()  # a fresh array: callers keep what they get


def register_gymnasium_ids() -> None:
    """Registers every id of `GYMNASIUM_IDS` (once; the env is built only by gymnasium.make)."""
    for env_id, adapter in GYMNASIUM_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id, entry_point="unified.envs.gymnasium_api:UnifiedGymEnv", kwargs={"adapter": adapter}
            )


register_gymnasium_ids()
