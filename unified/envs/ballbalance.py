"""BallBalance: the thesis's Unity 3DBall (section 4.4) rebuilt in MuJoCo, N platforms per call.

The Unity binary cannot be downloaded here, so this is the same task on MuJoCo: a 5 x 5
platform tilted by two velocity-driven hinges, a free ball (radius 0.5, 1 kg) on top. Each step
the agent sets the two tilt rates; the reward is +0.1 per step while the ball stays on the
platform and -1 on the step it falls (which terminates the episode); 1000 steps at most, so the
best episode scores 100, as in the thesis.

Axes: MuJoCo is z-up, so Unity's x and z platform rotations are the hinges about x and y here.
Observation (8 floats, Unity's layout): the two hinge angles, the ball's position relative to the
platform's centre (3, world axes) and the ball's velocity (3). Timing follows Unity's 3DBall:
0.02 s physics steps, one decision every 5 of them (0.1 s), at most 1.75 rad/s of tilt rate
(Unity turns the platform up to 2 degrees per physics step).

Why `mujoco.rollout`: all N envs' physics run in one C call from a [N, nstate] state array, so
the Python work per `step` is a few numpy operations whatever N is; one MjModel is shared.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless by default; _OffscreenRenderer reads it at first render

from dataclasses import dataclass
from typing import Optional

import mujoco
import numpy as np
import torch
from mujoco import rollout
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from unified.common.errors import UserError
from unified.config.settings import at_least, finite, positive
from unified.envs.base import ENVS, EnvConfig, MujocoSceneSpec, load_numpy_rng_state, numpy_rng_state

PLATFORM_HALF = (2.5, 2.5, 0.25)  # the platform box's half sizes (m)
BALL_RADIUS = 0.5  # m
TIMESTEP = 0.02  # s per physics step (Unity's fixed update)

MJCF = f"""
<mujoco model="ballbalance">
  <option timestep="{TIMESTEP}" integrator="implicitfast"/>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <!-- no shadows or reflections: software GL (Mesa llvmpipe) renders them slowly -->
    <light directional="true" pos="0 0 10" dir="0 0 -1" diffuse="0.7 0.7 0.7" castshadow="false"/>
    <camera name="side" pos="0 -9 5" xyaxes="1 0 0 0 0.486 0.874"/>
    <!-- visual only: an episode ends when the ball falls, so nothing needs to land anywhere -->
    <geom name="floor" type="plane" pos="0 0 -4" size="12 12 0.1" material="grid" contype="0" conaffinity="0"/>
    <body name="platform_x">
      <inertial pos="0 0 0" mass="0.1" diaginertia="0.01 0.01 0.01"/>
      <joint name="rot_x" type="hinge" axis="1 0 0" range="-0.5 0.5"/>
      <body name="platform">
        <joint name="rot_y" type="hinge" axis="0 1 0" range="-0.5 0.5"/>
        <geom name="platform" type="box" size="{PLATFORM_HALF[0]} {PLATFORM_HALF[1]} {PLATFORM_HALF[2]}" mass="5" \
rgba="0.35 0.55 0.85 1"/>
      </body>
    </body>
    <body name="ball" pos="0 0 {PLATFORM_HALF[2] + BALL_RADIUS}">
      <freejoint name="ball"/>
      <geom name="ball" type="sphere" size="{BALL_RADIUS}" mass="1" rgba="0.95 0.45 0.1 1"/>
    </body>
  </worldbody>
  <actuator>
    <!-- rate servos: torque = kv (commanded rate - hinge rate), integrated implicitly (stable at 0.02 s) -->
    <velocity name="rate_x" joint="rot_x" kv="1000" forcerange="-400 400"/>
    <velocity name="rate_y" joint="rot_y" kv="1000" forcerange="-400 400"/>
  </actuator>
</mujoco>
"""

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS  # time, qpos, qvel (no activations, mocap or plugins here)
QPOS, NQ = 1, 9  # qpos in the state vector: rot_x, rot_y, ball position (3), ball quaternion (4)
QVEL = QPOS + NQ  # qvel: rot_x rate, rot_y rate, ball linear velocity (3, world), angular (3)


@dataclass
class BallBalanceConfig(EnvConfig):
    name: str = "ballbalance"
    adapter: str = "ballbalance"
    max_steps: Optional[int] = positive(1000)  # truncation: 1000 steps x 0.1 = the thesis's 100-point maximum
    max_rate: float = positive(1.75)  # platform tilt rate (rad/s) at |action| = 1 (Unity: 2 degrees per 0.02 s)
    max_tilt: float = positive(0.5)  # hinge range (rad) on each axis (Unity: quaternion component 0.25, ~0.5 rad)
    frame_skip: int = positive(5, high=10_000)  # 0.02 s physics steps per action (Unity 3DBall decides every 5: 0.1 s)
    init_tilt: float = at_least(0, 0.17)  # initial platform angles drawn uniformly in +-this (rad; Unity: +-10 degrees)
    init_offset: float = at_least(
        0, 1.5
    )  # initial ball offset from the centre, uniform in +-this per axis (m; Unity: 1.5)
    init_speed: float = at_least(0, 0.5)  # initial ball velocity along the platform, uniform in +-this per axis (m/s)
    step_reward: float = finite(0.1)  # reward of each step the ball stays on the platform
    fall_reward: float = finite(-1.0)  # reward of the step the ball falls (the episode then terminates)
    render_size: int = positive(240, high=8192)  # height and width (pixels) of render()'s image


def _rotations(tilt_x: np.ndarray, tilt_y: np.ndarray) -> np.ndarray:
    """World-from-platform rotation matrices [N, 3, 3]: hinge x (outer body), then hinge y."""
    cx, sx, cy, sy = np.cos(tilt_x), np.sin(tilt_x), np.cos(tilt_y), np.sin(tilt_y)
    zero, one = np.zeros_like(cx), np.ones_like(cx)
    rx = np.stack([one, zero, zero, zero, cx, -sx, zero, sx, cx], -1).reshape(-1, 3, 3)
    ry = np.stack([cy, zero, sy, zero, one, zero, -sy, zero, cy], -1).reshape(-1, 3, 3)
    return rx @ ry


class BallBalanceEnv(EnvBase):
    """Unity 3DBall on MuJoCo: batch_size [num_envs], actions [num_envs, 2] in [-1, 1]."""

    _has_dynamic_specs = False
    observation_names = (
        "tilt_x",
        "tilt_y",
        "ball_x",
        "ball_y",
        "ball_z",
        "ball_vx",
        "ball_vy",
        "ball_vz",
    )  # replays' names

    def __init__(self, num_envs: int = 1, cfg: Optional[BallBalanceConfig] = None, device="cpu"):
        super().__init__(batch_size=torch.Size([num_envs]), device=device)
        self.cfg = cfg = cfg or BallBalanceConfig()
        if cfg.frame_skip < 1 or cfg.max_rate <= 0 or cfg.max_tilt <= 0 or cfg.render_size < 1:
            raise UserError(
                f"env: ballbalance needs frame_skip >= 1 and max_rate, max_tilt, render_size > 0 (got frame_skip="
                f"{cfg.frame_skip}, max_rate={cfg.max_rate}, max_tilt={cfg.max_tilt}, render_size={cfg.render_size})"
            )
        self.num_envs = num_envs
        self.model = mujoco.MjModel.from_xml_string(MJCF)
        self.model.jnt_range[:] = [-cfg.max_tilt, cfg.max_tilt]
        self.model.vis.global_.offwidth = self.model.vis.global_.offheight = cfg.render_size  # render()'s buffer
        self._data = mujoco.MjData(self.model)  # scratch data for rollout, render and poses
        self.nstate = mujoco.mj_stateSize(self.model, STATE_SPEC)
        self.state = np.zeros((num_envs, self.nstate))
        mujoco.mj_getState(self.model, self._data, self.state[0], STATE_SPEC)
        self.state[:] = self.state[0]
        # rollout's arguments, made once: the model once per env (one shared MjModel), and the
        # outputs it writes every substep into (no sensors: an empty sensordata)
        self._models = [self.model] * num_envs
        self._out = np.zeros((num_envs, cfg.frame_skip, self.nstate))
        self._sensordata = np.zeros((num_envs, cfg.frame_skip, 0))
        self._runner = rollout.Rollout(nthread=0)  # calling thread: 2 shared cores, and deterministic
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self.rngs = [np.random.default_rng(s) for s in np.random.SeedSequence().spawn(num_envs)]
        self._renderer: Optional[_OffscreenRenderer] = None

        self.observation_spec = Composite(observation=Unbounded(shape=(num_envs, 8), device=device), shape=(num_envs,))
        self.action_spec = Bounded(-1.0, 1.0, shape=(num_envs, 2), device=device)
        self.reward_spec = Unbounded(shape=(num_envs, 1), device=device)
        flag = Categorical(2, shape=(num_envs, 1), dtype=torch.bool, device=device)
        self.done_spec = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=(num_envs,))

    # ------------------------------------------------------------------ TorchRL hooks
    def _set_seed(self, seed: Optional[int]) -> None:
        # one stream per env: env i's episodes depend on its own seed and actions only, whatever
        # the other envs do (and env 0 of N matches the single env with the same seed)
        self.rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(self.num_envs)]

    def replay_scene(self) -> MujocoSceneSpec:
        """Copy 0's platform and ball, for replays drawn in 3D (unified.envs.base.scene_spec)."""
        return MujocoSceneSpec(self.model, lambda data: mujoco.mj_setState(self.model, data, self.state[0], STATE_SPEC))

    def sim_state(self) -> dict:
        """Every env's MuJoCo state, step counter and generator (unified.envs.base.env_state).

        That is all: each rollout call starts from `self.state` alone (no solver warmstart carries
        over from the scratch MjData), so there is no hidden MuJoCo state between steps.
        """
        return {
            "state": torch.from_numpy(self.state.copy()),
            "steps": torch.from_numpy(self.steps.copy()),
            "rngs": [numpy_rng_state(rng) for rng in self.rngs],
        }

    def load_sim_state(self, state: dict) -> None:
        if len(state["rngs"]) != self.num_envs:
            raise ValueError(f"ballbalance state of {len(state['rngs'])} envs; this env has {self.num_envs}")
        self.state[...] = state["state"].numpy()
        self.steps[...] = state["steps"].numpy()
        self.rngs = [load_numpy_rng_state(rng, saved) for rng, saved in zip(self.rngs, state["rngs"])]

    def _reset(self, tensordict: Optional[TensorDictBase]) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        mask = np.ones(self.num_envs, dtype=bool) if reset is None else reset.reshape(self.num_envs).cpu().numpy()
        if mask.any():
            self.state[mask] = self._initial_states(np.flatnonzero(mask))
            self.steps[mask] = 0
        done = torch.zeros(self.num_envs, 1, dtype=torch.bool, device=self.device)
        return TensorDict(
            {"observation": self._observation(), "done": done, "terminated": done.clone(), "truncated": done.clone()},
            batch_size=self.batch_size,
            device=self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").reshape(self.num_envs, 2).detach().cpu().numpy().astype(np.float64)
        rates = np.clip(action, -1.0, 1.0) * self.cfg.max_rate
        control = np.repeat(rates[:, None, :], self.cfg.frame_skip, axis=1)  # held for the whole decision
        # skip_checks: the arrays are ours, float64, C-contiguous and of the right shapes, so rollout's checks are
        # pure per-call cost
        self._runner.rollout(
            self._models,
            [self._data],
            self.state,
            control,
            nstep=self.cfg.frame_skip,
            state=self._out,
            sensordata=self._sensordata,
            skip_checks=True,
        )
        self.state[:] = self._out[:, -1]
        self.steps += 1

        terminated = self._fallen()
        truncated = (
            ~terminated & (self.steps >= self.cfg.max_steps) if self.cfg.max_steps else np.zeros_like(terminated)
        )
        reward = np.where(terminated, self.cfg.fall_reward, self.cfg.step_reward)
        as_flag = lambda x: torch.from_numpy(x).to(self.device).unsqueeze(-1)  # noqa: E731
        return TensorDict(
            {
                "observation": self._observation(),
                "reward": torch.from_numpy(reward.astype(np.float32)).to(self.device).unsqueeze(-1),
                "done": as_flag(terminated | truncated),
                "terminated": as_flag(terminated),
                "truncated": as_flag(truncated),
            },
            batch_size=self.batch_size,
            device=self.device,
        )

    # ------------------------------------------------------------------ the task
    def _initial_states(self, envs: np.ndarray) -> np.ndarray:
        """Random tilts, the ball resting on the tilted top at a random offset, rolling along it."""
        cfg, n = self.cfg, len(envs)
        u = 2.0 * np.stack([self.rngs[i].random(6) for i in envs]) - 1.0  # [n, 6] uniform in [-1, 1)
        tilt, offset, speed = u[:, 0:2] * cfg.init_tilt, u[:, 2:4] * cfg.init_offset, u[:, 4:6] * cfg.init_speed
        rot = _rotations(tilt[:, 0], tilt[:, 1])
        zeros = np.zeros(n)
        # 1 mm above the top, in the platform's frame, then to world
        local = np.stack([offset[:, 0], offset[:, 1], np.full(n, PLATFORM_HALF[2] + BALL_RADIUS + 1e-3)], -1)
        position = np.einsum("nij,nj->ni", rot, local)
        velocity = np.einsum("nij,nj->ni", rot, np.stack([speed[:, 0], speed[:, 1], zeros], -1))
        normal = rot[:, :, 2]
        spin = np.cross(normal, velocity) / BALL_RADIUS  # rolling, not skidding

        state = np.zeros((n, self.nstate))
        state[:, QPOS : QPOS + 2] = tilt
        state[:, QPOS + 2 : QPOS + 5] = position
        state[:, QPOS + 5] = 1.0  # identity quaternion
        state[:, QVEL + 2 : QVEL + 5] = velocity
        state[:, QVEL + 5 : QVEL + 8] = spin
        return state

    def _fallen(self) -> np.ndarray:
        """Ball centre past an edge (by more than its radius) or below the platform's top surface."""
        s = self.state
        cx, sx, cy, sy = np.cos(s[:, QPOS]), np.sin(s[:, QPOS]), np.cos(s[:, QPOS + 1]), np.sin(s[:, QPOS + 1])
        px, py, pz = s[:, QPOS + 2], s[:, QPOS + 3], s[:, QPOS + 4]
        # the ball in the platform's frame: Ry^T Rx^T p, written out (cheaper than matrices per step)
        qy, qz = cx * py + sx * pz, -sx * py + cx * pz
        local_x, local_y, local_z = cy * px - sy * qz, qy, sy * px + cy * qz
        off_edge = (np.abs(local_x) > PLATFORM_HALF[0] + BALL_RADIUS) | (
            np.abs(local_y) > PLATFORM_HALF[1] + BALL_RADIUS
        )
        return off_edge | (local_z < PLATFORM_HALF[2])

    def _observation(self) -> torch.Tensor:
        s = self.state
        obs = np.concatenate([s[:, QPOS : QPOS + 2], s[:, QPOS + 2 : QPOS + 5], s[:, QVEL + 2 : QVEL + 5]], -1)
        return torch.from_numpy(obs.astype(np.float32)).to(self.device)

    # ------------------------------------------------------------------ viewing
    def body_poses(self) -> dict[str, dict[str, np.ndarray]]:
        """Positions [N, 3] and quaternions [N, 4] (w, x, y, z) of "platform" and "ball", world frame.

        With PLATFORM_HALF and BALL_RADIUS this is all a 3D replay needs to draw every env.
        """
        half_x, half_y = self.state[:, QPOS] / 2, self.state[:, QPOS + 1] / 2
        cx, sx, cy, sy = np.cos(half_x), np.sin(half_x), np.cos(half_y), np.sin(half_y)
        platform_quat = np.stack([cx * cy, sx * cy, cx * sy, sx * sy], -1)  # q_x(tilt_x) * q_y(tilt_y)
        return {
            "platform": {"position": np.zeros((self.num_envs, 3)), "quaternion": platform_quat},
            "ball": {
                "position": self.state[:, QPOS + 2 : QPOS + 5].copy(),
                "quaternion": self.state[:, QPOS + 5 : QPOS + 9].copy(),
            },
        }

    def render(self, env_index: int = 0) -> np.ndarray:
        """An RGB image [H, W, 3] uint8 of env `env_index` from the side camera (EGL when headless)."""
        if self._renderer is None:
            self._renderer = _OffscreenRenderer(self.model, self.cfg.render_size, camera="side")
        mujoco.mj_setState(self.model, self._data, self.state[env_index], STATE_SPEC)
        mujoco.mj_forward(self.model, self._data)
        return self._renderer.render(self._data)

    def close(self, *, raise_if_closed: bool = True) -> None:
        if self._renderer is not None:
            self._renderer.close()  # free the GL context now, not at interpreter exit
            self._renderer = None
        super().close(raise_if_closed=raise_if_closed)


class _OffscreenRenderer:
    """mujoco.Renderer's offscreen path, with the GL backend chosen when it is first used.

    mujoco.Renderer takes the backend fixed when `mujoco` was first imported, and torchrl imports
    mujoco before this module runs, so MUJOCO_GL=egl set here would come too late for it (it then
    tries GLFW, which needs a display). This reads MUJOCO_GL itself, as gymnasium's renderer does.
    """

    def __init__(self, model: mujoco.MjModel, size: int, camera: str):
        backend = os.environ.get("MUJOCO_GL", "egl").lower()
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        else:
            from mujoco.glfw import GLContext
        self.gl = GLContext(size, size)
        self.gl.make_current()
        self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
        self.model, self.scene, self.option = model, mujoco.MjvScene(model, maxgeom=100), mujoco.MjvOption()
        self.camera = mujoco.MjvCamera()
        self.camera.type, self.camera.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, model.camera(camera).id
        self.rect = mujoco.MjrRect(0, 0, size, size)
        self.pixels = np.zeros((size, size, 3), dtype=np.uint8)

    def render(self, data: mujoco.MjData) -> np.ndarray:
        self.gl.make_current()
        mujoco.mjv_updateScene(self.model, data, self.option, None, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        mujoco.mjr_render(self.rect, self.scene, self.context)
        mujoco.mjr_readPixels(self.pixels, None, self.rect, self.context)
        return np.flipud(self.pixels).copy()  # OpenGL's rows run bottom-up

    def close(self) -> None:
        self.context.free()
        self.gl.free()


@ENVS.register("ballbalance", config=BallBalanceConfig)
def build_ballbalance(cfg: BallBalanceConfig, num_envs: int, device: torch.device) -> EnvBase:
    return BallBalanceEnv(num_envs, cfg, device=device)
