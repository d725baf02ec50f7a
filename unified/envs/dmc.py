"""DeepMind Control Suite tasks (`env=dmc env.domain=cheetah env.task=run`), N copies per step call.

Any suite domain/task; state observations (every entry of dm_control's observation dict,
flattened and concatenated in its order) or pixels (`env.pixels=true`: camera frames rendered at
the target size, then the same TorchRL image transforms as the gym adapter's pixels).

Why our own EnvBase over N dm_control envs rather than TorchRL's DMControlEnv per copy batched
with SerialEnv/ParallelEnv: SerialEnv runs TorchRL's whole step machinery (spec checks,
TensorDicts) once per copy, and ParallelEnv a process per copy (slower than one process on the
2 cores here). Here one TensorDict is built per call for all copies and the per-copy work is
dm_control's own step plus a numpy concatenation; scripts/bench_envs.py compares it with raw
dm_control stepping.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; dm_control reads it when first imported

from dataclasses import dataclass
from typing import Optional

import mujoco
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, TransformedEnv

from unified.common.errors import UserError
from unified.config.settings import at_least, positive
from unified.envs.base import (
    ENVS,
    EnvConfig,
    InexactState,
    MujocoSceneSpec,
    copy_mujoco_positions,
    is_stateless,
    load_mujoco_state,
    load_object_state,
    mujoco_state,
    object_state,
)
from unified.envs.gym import image_transforms


@dataclass
class DMCConfig(EnvConfig):
    name: str = "dmc"
    adapter: str = "dmc"
    domain: str = "cheetah"  # a dm_control suite domain (cartpole, walker, cheetah, ...)
    task: str = "run"  # a task of that domain (suite.ALL_TASKS lists the pairs)
    pixels: bool = False  # observe camera frames instead of the flattened state
    image_size: int = positive(84, high=8192)  # pixels: height and width of the rendered frame
    grayscale: bool = True  # pixels: one luminance channel; false keeps 3 (RGB)
    camera: int = at_least(0, 0, high=1024)  # pixels: the camera id to render (quadruped's usual view is 2)
    action_repeat: int = positive(1, high=10_000)  # env steps per action, rewards summed (pixel agents often use 2-8)
    render_shadows: bool = False  # pixels: keep shadows and reflections (much slower frames with software GL)


def load_task(domain: str, task: str):
    from dm_control import suite

    if (domain, task) not in suite.ALL_TASKS:
        tasks = ", ".join(t for d, t in suite.ALL_TASKS if d == domain)
        hint = (
            f"tasks of {domain}: {tasks}" if tasks else f"domains: {', '.join(sorted({d for d, _ in suite.ALL_TASKS}))}"
        )
        raise UserError(f"dm_control has no task {domain}-{task}; {hint}")
    return suite.load(domain, task)


class DMControlBatch(EnvBase):
    """N dm_control envs behind one EnvBase: batch_size [N], "observation" float32 [N, D] or uint8 [N, H, W, 3]."""

    _has_dynamic_specs = False

    def __init__(self, cfg: DMCConfig, num_envs: int, device="cpu"):
        super().__init__(batch_size=torch.Size([num_envs]), device=device)
        self.cfg, self.num_envs = cfg, num_envs
        self.envs = [load_task(cfg.domain, cfg.task) for _ in range(num_envs)]
        if cfg.pixels and not cfg.render_shadows:
            for env in self.envs:
                env.physics.model.light_castshadow[:] = 0
                env.physics.model.mat_reflectance[:] = 0
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self._obs: Optional[np.ndarray] = None  # the latest observation of every env

        spec = self.envs[0].action_spec()
        low = torch.tensor(np.broadcast_to(spec.minimum, spec.shape), dtype=torch.float32)
        high = torch.tensor(np.broadcast_to(spec.maximum, spec.shape), dtype=torch.float32)
        self.action_spec = Bounded(
            low.expand(num_envs, *spec.shape),
            high.expand(num_envs, *spec.shape),
            shape=(num_envs, *spec.shape),
            device=device,
        )
        if cfg.pixels:
            size = cfg.image_size
            observation = Bounded(0, 255, shape=(num_envs, size, size, 3), dtype=torch.uint8, device=device)
        else:
            dim = sum(int(np.prod(s.shape)) for s in self.envs[0].observation_spec().values())
            observation = Unbounded(shape=(num_envs, dim), device=device)
        self.observation_spec = Composite(observation=observation, shape=(num_envs,))
        self.reward_spec = Unbounded(shape=(num_envs, 1), device=device)
        flag = Categorical(2, shape=(num_envs, 1), dtype=torch.bool, device=device)
        self.done_spec = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=(num_envs,))

    def _observe(self, i: int, timestep) -> np.ndarray:
        if self.cfg.pixels:
            size = self.cfg.image_size
            return self.envs[i].physics.render(height=size, width=size, camera_id=self.cfg.camera)
        return np.concatenate([np.asarray(v, dtype=np.float32).ravel() for v in timestep.observation.values()])

    def _set_seed(self, seed: Optional[int]) -> None:
        # one independent stream per copy (SeedSequence.spawn: runs with seeds s and s+1 share none)
        for env, child in zip(self.envs, np.random.SeedSequence(seed).spawn(self.num_envs)):
            env.task.random.seed(int(child.generate_state(1)[0]))

    def _reset(self, tensordict: Optional[TensorDictBase]) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        envs = range(self.num_envs) if reset is None else np.flatnonzero(reset.reshape(self.num_envs).cpu().numpy())
        for i in envs:
            obs = self._observe(i, self.envs[i].reset())
            if self._obs is None:
                self._obs = np.zeros((self.num_envs, *obs.shape), dtype=obs.dtype)
            self._obs[i] = obs
            self.steps[i] = 0
        done = torch.zeros(self.num_envs, 1, dtype=torch.bool, device=self.device)
        return TensorDict(
            {
                "observation": torch.from_numpy(self._obs.copy()).to(self.device),
                "done": done,
                "terminated": done.clone(),
                "truncated": done.clone(),
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict.get("action").detach().cpu().numpy().astype(np.float64)
        reward = np.zeros(self.num_envs, dtype=np.float32)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        for i, env in enumerate(self.envs):
            for _ in range(self.cfg.action_repeat):
                timestep = env.step(actions[i])
                reward[i] += timestep.reward or 0.0
                if timestep.last():
                    break
            self._obs[i] = self._observe(i, timestep)
            self.steps[i] += 1
            if timestep.last():  # dm_control: discount 0 ends the task, otherwise its time limit
                terminated[i] = timestep.discount == 0.0
                truncated[i] = not terminated[i]
        if self.cfg.max_steps:
            truncated |= ~terminated & (self.steps >= self.cfg.max_steps)
        flag = lambda x: torch.from_numpy(x).to(self.device).unsqueeze(-1)  # noqa: E731
        return TensorDict(
            {
                "observation": torch.from_numpy(self._obs.copy()).to(self.device),
                "reward": flag(reward),
                "done": flag(terminated | truncated),
                "terminated": flag(terminated),
                "truncated": flag(truncated),
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    # ------------------------------------------------------------------ exact resume
    def sim_state(self) -> dict:
        """Each copy's MuJoCo state (with the model arrays tasks move, such as reacher's target),
        its step count and the task's attributes with its RandomState (unified.envs.base.env_state)."""
        copies = []
        for i, env in enumerate(self.envs):
            where = f"dm_control {self.cfg.domain}-{self.cfg.task} copy {i}"
            copy = {"physics": mujoco_state(env.physics.model.ptr, env.physics.data.ptr)}
            for key, obj, skip in (("environment", env, ("_physics", "_task")), ("task", env.task, ())):
                copy[key], objects = object_state(obj, skip)
                unsaved = [name for name, value in objects.items() if not is_stateless(value)]
                if unsaved:
                    raise InexactState(
                        f"{where}: {type(obj).__name__}.{unsaved[0]} is a {type(objects[unsaved[0]]).__qualname__}, "
                        "whose state cannot be saved"
                    )
            copies.append(copy)
        return {
            "steps": torch.from_numpy(self.steps.copy()),
            "obs": None if self._obs is None else torch.from_numpy(self._obs.copy()),
            "copies": copies,
        }

    def load_sim_state(self, state: dict) -> None:
        if len(state["copies"]) != self.num_envs:
            raise ValueError(f"dm_control state of {len(state['copies'])} copies; this env has {self.num_envs}")
        for env, copy in zip(self.envs, state["copies"]):
            load_object_state(env, copy["environment"])
            load_object_state(env.task, copy["task"])
            physics = env.physics
            load_mujoco_state(physics.model.ptr, physics.data.ptr, copy["physics"])
            contexts = getattr(physics, "_contexts", None)
            if (
                contexts is not None and physics.model.nhfield
            ):  # a redrawn terrain (quadruped escape) goes to the GPU too
                with contexts.gl.make_current() as ctx:
                    for i in range(physics.model.nhfield):
                        ctx.call(mujoco.mjr_uploadHField, physics.model.ptr, contexts.mujoco.ptr, i)
        self.steps[...] = state["steps"].numpy()
        self._obs = None if state["obs"] is None else state["obs"].numpy().copy()

    def replay_scene(self) -> MujocoSceneSpec:
        """Copy 0's MuJoCo model, for replays drawn in 3D (unified.envs.base.scene_spec)."""
        physics = self.envs[0].physics
        return MujocoSceneSpec(physics.model.ptr, copy_mujoco_positions(physics.data.ptr))

    def render(self, env_index: int = 0, size: int = 240) -> np.ndarray:
        """An RGB image [size, size, 3] uint8 of copy `env_index` (for videos and replays)."""
        return self.envs[env_index].physics.render(height=size, width=size, camera_id=self.cfg.camera)

    def close(self, *, raise_if_closed: bool = True) -> None:
        if not self.is_closed:
            for env in self.envs:
                env.close()  # frees the GL contexts now, not at interpreter exit
        super().close(raise_if_closed=raise_if_closed)


@ENVS.register("dmc", config=DMCConfig)
def build_dmc(cfg: DMCConfig, num_envs: int, device: torch.device) -> EnvBase:
    env = DMControlBatch(cfg, num_envs, device=device)
    if cfg.pixels:
        return TransformedEnv(env, image_transforms(cfg.image_size, cfg.grayscale))
    return env
