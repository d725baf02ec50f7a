"""Replays: what a trained agent does, as a Rerun recording.

    unified-replay RUN_DIR_OR_CHECKPOINT [episodes=N] [out=FILE.rrd] [seed=INT] [max_steps=INT]

rebuilds the run's env and algorithm from its config.yaml, loads the policy of its newest
checkpoint (or of the checkpoint folder given) with `torch.load(weights_only=True)`, plays N
greedy episodes (ExplorationType.DETERMINISTIC, eval mode) on one env copy and writes
<run>/replay.rrd (replay_1.rrd, ... when that exists: nothing is overwritten). `rerun FILE.rrd`
opens it laid out to watch. During training, `logger=rerun logger.replay_every=N` draws one such
episode into the run's recording.rrd every N frames with the same code (docs/replays.md).

Pieces, top to bottom:
  - scenes: how an env copy's state is drawn. MuJoCo envs (BallBalance, gymnasium MuJoCo and
    robotics, dm_control) as 3D primitives built from the model's geoms, moved by their bodies'
    poses; CartPole (ours or gymnasium's) as 2D boxes and lines; Catch and Driving as the image of
    their own `render(env_index)`;
  - `Replayer`: plays one episode and keeps, per step, the observation the policy was given, the
    scene, the action, the reward and what the algorithm thinks of the state (V(s), Q-values,
    action probabilities: whatever it has);
  - `draw_episode` / `replay_views`: an episode into a RecordingStream, and the views to watch it;
  - the CLI: user mistakes are one line on stderr and exit status 2 (unified.errors.UserError).
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import inspect
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import torch
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException
from tensordict import TensorDictBase
from torchrl.data import OneHot
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from unified.errors import UserError

ROOT = "replay"  # every replay entity lives under /replay (also inside a training recording)
DEFAULT_MAX_STEPS = 10_000  # an episode still running after this many steps is cut (and says so)
USAGE = "usage: unified-replay RUN_DIR_OR_CHECKPOINT [episodes=N] [out=FILE.rrd] [seed=INT] [max_steps=INT]"
HELP = f"""{USAGE}

Plays a trained policy greedily and writes a Rerun recording: `rerun FILE.rrd` to watch it.
  RUN_DIR_OR_CHECKPOINT  a run folder (its newest checkpoint) or one of its checkpoints/ckpt_* folders
  episodes=N             episodes to play, one after another on the `step` timeline (default 1)
  out=FILE.rrd           where to write (default RUN/replay.rrd, else replay_1.rrd, ...; never overwritten)
  seed=INT               the env's seed (default: the seed of the run's evaluations)
  max_steps=INT          cut an episode still running after this many steps (default {DEFAULT_MAX_STEPS})
Entities, timelines and views: docs/replays.md"""

# Names for the observation entries and actions of the native envs (others are numbered).
OBSERVATION_NAMES = {
    "cartpole": ["x", "x_dot", "theta", "theta_dot"],
    "ballbalance": ["tilt_x", "tilt_y", "ball_x", "ball_y", "ball_z", "ball_vx", "ball_vy", "ball_vz"],
}
ACTION_NAMES = {
    "cartpole": ["left", "right"],
    "catch": ["stay", "up", "down"],
    "driving": ["accelerate", "left", "right", "brake"],
}


# ---------------------------------------------------------------------------------------- scenes
class Scene(ABC):
    """How one env copy is drawn: `snapshot()` captures its state now (cheap numpy copies),
    `draw` logs a snapshot, `log_static` what never moves, `view` the view that shows it."""

    survives_done = True  # False: the env resets itself when an episode ends (gymnasium autoreset)

    @abstractmethod
    def snapshot(self) -> Any:
        """The env copy's state now, to draw later."""

    def log_static(self, rec: rr.RecordingStream, path: str) -> None:
        pass

    @abstractmethod
    def draw(self, rec: rr.RecordingStream, path: str, snapshot: Any) -> None:
        """Logs one snapshot under `path`."""

    def view(self, path: str) -> rrb.View:
        return rrb.Spatial2DView(origin=path, name="Scene")


class ImageScene(Scene):
    """An env that draws itself (Catch, Driving): its `render(0)` image, HxWx3 uint8."""

    def __init__(self, render: Callable[[], np.ndarray]):
        self.render = render

    def snapshot(self) -> np.ndarray:
        return np.asarray(self.render())

    def draw(self, rec, path, snapshot) -> None:
        rec.log(f"{path}/image", rr.Image(snapshot))


class CartPoleScene(Scene):
    """Cart and pole as 2D shapes, in metres (y down, as 2D views have it)."""

    CART_HALF = (0.25, 0.125)

    def __init__(self, state: Callable[[], tuple[float, float]], half_length: float, x_threshold: float, survives_done: bool = True):
        self.state, self.pole = state, 2 * half_length
        self.x_threshold, self.survives_done = x_threshold, survives_done

    def snapshot(self) -> tuple[float, float]:
        x, theta = self.state()
        return float(x), float(theta)

    def log_static(self, rec, path) -> None:
        ground, edge = self.CART_HALF[1], self.x_threshold
        rec.log(f"{path}/track", rr.LineStrips2D([[[-edge - 0.5, ground], [edge + 0.5, ground]]], radii=0.01,
                                                 colors=[(90, 90, 90)]), static=True)
        rec.log(f"{path}/limits", rr.LineStrips2D([[[-edge, ground], [-edge, ground - 0.3]], [[edge, ground], [edge, ground - 0.3]]],
                                                  radii=0.01, colors=[(200, 60, 50)], labels=["x limit", "x limit"]), static=True)

    def draw(self, rec, path, snapshot) -> None:
        x, theta = snapshot
        axle = (x, -self.CART_HALF[1])
        tip = (x + self.pole * np.sin(theta), -self.CART_HALF[1] - self.pole * np.cos(theta))
        rec.log(f"{path}/cart", rr.Boxes2D(centers=[(x, 0.0)], half_sizes=[self.CART_HALF], colors=[(40, 40, 40)]))
        rec.log(f"{path}/pole", rr.LineStrips2D([[axle, tip]], radii=0.03, colors=[(200, 130, 70)]))

    def view(self, path: str) -> rrb.View:
        reach = self.x_threshold + 0.6
        bounds = rrb.VisualBounds2D(x_range=[-reach, reach], y_range=[-self.pole - 0.5, 0.5])
        return rrb.Spatial2DView(origin=path, name="Scene", visual_bounds=bounds)


class MujocoScene(Scene):
    """A MuJoCo model's visible geoms as Rerun primitives (boxes, ellipsoids, capsules,
    cylinders, meshes), each under its body; a step logs only the bodies' poses, so the viewer
    can orbit the scene in 3D. `sync(data)` copies the env copy's positions into scratch data."""

    def __init__(self, model, sync: Callable[[Any], None], survives_done: bool = True):
        import mujoco

        self.mujoco, self.model, self.sync, self.survives_done = mujoco, model, sync, survives_done
        self.data = mujoco.MjData(model)
        self.geoms = [g for g in range(model.ngeom) if self._primitive(g) is not None]
        bodies = sorted({int(model.geom_bodyid[g]) for g in self.geoms})
        # welded to the world and not mocap: the pose never changes, so it is logged once
        self.fixed = [b for b in bodies if model.body_weldid[b] == 0 and model.body_mocapid[b] < 0]
        self.moving = [b for b in bodies if b not in self.fixed]
        self.names = {b: rr.escape_entity_path_part(model.body(b).name or f"body_{b}") for b in bodies}

    def _primitive(self, g: int):
        """The archetype drawing geom `g` in its own frame, or None (invisible, or hfield/SDF)."""
        mj, m = self.mujoco, self.model
        if m.geom_group[g] > 2:  # groups 3-5: collision-only by MuJoCo's convention (hidden by its viewer)
            return None
        material = m.geom_matid[g]
        rgba = m.mat_rgba[material] if material >= 0 else m.geom_rgba[g]
        if rgba[3] <= 0:
            return None
        if material >= 0 and (np.asarray(m.mat_texid[material]) >= 0).any():  # a texture (floors' checkers): its mean, roughly
            rgba = np.array([0.45, 0.5, 0.55, rgba[3]]) * np.array([*rgba[:3], 1.0])
        color = [np.round(np.clip(rgba, 0, 1) * 255).astype(np.uint8)]
        size, kind, solid = m.geom_size[g], m.geom_type[g], rr.components.FillMode.Solid
        if kind == mj.mjtGeom.mjGEOM_BOX:
            return rr.Boxes3D(half_sizes=[size], colors=color, fill_mode=solid)
        if kind == mj.mjtGeom.mjGEOM_PLANE:  # size 0 means infinite: drawn 10 m wide
            return rr.Boxes3D(half_sizes=[[size[0] or 10.0, size[1] or 10.0, 1e-3]], colors=color, fill_mode=solid)
        if kind == mj.mjtGeom.mjGEOM_SPHERE:
            return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=color, fill_mode=solid)
        if kind == mj.mjtGeom.mjGEOM_ELLIPSOID:
            return rr.Ellipsoids3D(half_sizes=[size], colors=color, fill_mode=solid)
        if kind == mj.mjtGeom.mjGEOM_CAPSULE:  # Rerun's capsule starts at its translation and runs along +z
            return rr.Capsules3D(lengths=[2 * size[1]], radii=[size[0]], translations=[[0, 0, -size[1]]], colors=color,
                                 fill_mode=solid)
        if kind == mj.mjtGeom.mjGEOM_CYLINDER:
            return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=color, fill_mode=solid)
        if kind == mj.mjtGeom.mjGEOM_MESH and m.geom_dataid[g] >= 0:
            mesh = m.geom_dataid[g]
            v0, nv, f0, nf = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh], m.mesh_faceadr[mesh], m.mesh_facenum[mesh]
            return rr.Mesh3D(vertex_positions=m.mesh_vert[v0 : v0 + nv], triangle_indices=m.mesh_face[f0 : f0 + nf],
                             albedo_factor=color[0])
        return None

    def _poses(self, bodies: list[int]) -> tuple[np.ndarray, np.ndarray]:
        self.sync(self.data)
        self.mujoco.mj_kinematics(self.model, self.data)
        return self.data.xpos[bodies].copy(), self.data.xquat[bodies][:, [1, 2, 3, 0]].copy()  # wxyz -> xyzw

    def snapshot(self) -> tuple[np.ndarray, np.ndarray]:
        return self._poses(self.moving)

    def log_static(self, rec, path) -> None:
        m = self.model
        rec.log(path, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # MuJoCo is z-up
        for g in self.geoms:
            entity = f"{path}/{self.names[int(m.geom_bodyid[g])]}/{rr.escape_entity_path_part(m.geom(g).name or f'geom_{g}')}"
            rec.log(entity, rr.Transform3D(translation=m.geom_pos[g], quaternion=rr.Quaternion(xyzw=m.geom_quat[g][[1, 2, 3, 0]])),
                    static=True)
            rec.log(entity, self._primitive(g), static=True)
        positions, quaternions = self._poses(self.fixed)
        for b, p, q in zip(self.fixed, positions, quaternions):
            rec.log(f"{path}/{self.names[b]}", rr.Transform3D(translation=p, quaternion=rr.Quaternion(xyzw=q)), static=True)

    def draw(self, rec, path, snapshot) -> None:
        for b, p, q in zip(self.moving, *snapshot):
            rec.log(f"{path}/{self.names[b]}", rr.Transform3D(translation=p, quaternion=rr.Quaternion(xyzw=q)))

    def view(self, path: str) -> rrb.View:
        """From the side (-y) at 2.5 times the moving bodies' radius, following a robot that walks
        away; fitting the whole scene would show a cheetah as a dot on its 80 m floor."""
        m, data = self.model, self.mujoco.MjData(self.model)
        moving = [g for g in self.geoms if int(m.geom_bodyid[g]) in self.moving]
        if not moving:
            return rrb.Spatial3DView(origin=path, name="Scene (3D: drag to orbit)")
        self.mujoco.mj_kinematics(m, data)  # the model's reference pose
        centres, reach = data.geom_xpos[moving], m.geom_rbound[moving][:, None]
        low, high = (centres - reach).min(0), (centres + reach).max(0)
        centre, radius = (low + high) / 2, max(float(np.linalg.norm(high - low)) / 2, 0.1)
        root = self._tracked_root()
        eye = rrb.EyeControls3D(position=centre + radius * np.array([0.0, -2.5, 1.0]), look_target=centre, eye_up=[0.0, 0.0, 1.0],
                                tracking_entity=None if root is None else f"{path}/{self.names[root]}")
        return rrb.Spatial3DView(origin=path, name="Scene (3D: drag to orbit)", eye_controls=eye)

    def _tracked_root(self) -> Optional[int]:
        """The moving root body with the largest subtree, if it can translate (free or slide joint)."""
        m, mj = self.model, self.mujoco
        roots = [b for b in self.moving if m.body_parentid[b] == 0]
        if not roots:
            return None
        size = {b: int(np.sum(m.body_rootid == b)) for b in roots}
        root = max(roots, key=lambda b: size[b])
        joints = m.jnt_type[m.jnt_bodyid == root]
        translates = np.isin(joints, [mj.mjtJoint.mjJNT_FREE, mj.mjtJoint.mjJNT_SLIDE]).any()
        return root if translates else None


def _innermost(env: EnvBase) -> EnvBase:
    while isinstance(env, TransformedEnv):
        env = env.base_env
    return env


def _copy_positions(src) -> Callable[[Any], None]:
    def sync(data) -> None:
        data.qpos[:] = src.qpos
        if data.mocap_pos.size:
            data.mocap_pos[:] = src.mocap_pos
            data.mocap_quat[:] = src.mocap_quat

    return sync


def scene_for(env: EnvBase) -> Optional[Scene]:
    """The scene of copy 0 of `env`, or None for an env we cannot draw."""
    from torchrl.envs import GymWrapper

    from unified.envs.ballbalance import STATE_SPEC, BallBalanceEnv
    from unified.envs.cartpole import CartPoleEnv
    from unified.envs.dmc import DMControlBatch

    base = _innermost(env)
    if isinstance(base, BallBalanceEnv):
        import mujoco

        return MujocoScene(base.model, lambda data: mujoco.mj_setState(base.model, data, base.state[0], STATE_SPEC))
    if isinstance(base, DMControlBatch):
        physics = base.envs[0].physics
        return MujocoScene(physics.model.ptr, _copy_positions(physics.data.ptr))
    if isinstance(base, CartPoleEnv):
        return CartPoleScene(lambda: base.state[0, [0, 2]].tolist(), base.length, base.x_threshold)
    if isinstance(base, GymWrapper):
        import mujoco
        from gymnasium.envs.classic_control.cartpole import CartPoleEnv as GymCartPole

        single = base._env.envs[0].unwrapped if hasattr(base._env, "envs") else base._env.unwrapped
        # after a step that ends an episode the vector env has already reset this copy (SAME_STEP autoreset)
        if isinstance(getattr(single, "model", None), mujoco.MjModel) and isinstance(getattr(single, "data", None), mujoco.MjData):
            return MujocoScene(single.model, _copy_positions(single.data), survives_done=False)
        if isinstance(single, GymCartPole):
            return CartPoleScene(lambda: (single.state[0], single.state[2]), single.length, single.x_threshold, survives_done=False)
        return None
    render = getattr(base, "render", None)
    if callable(render):
        kwargs = {"scale": 2} if "scale" in inspect.signature(render).parameters else {}
        return ImageScene(lambda: render(0, **kwargs))
    return None


def steps_per_second(env: EnvBase) -> float:
    """The env's own pace (for playback), 30 where it has none."""
    base = _innermost(env)
    for seconds in (getattr(getattr(base, "cfg", None), "dt", None),  # Driving
                    getattr(base, "tau", None)):  # CartPole
        if isinstance(seconds, (int, float)) and seconds > 0:
            return 1.0 / seconds
    cfg = getattr(base, "cfg", None)
    if hasattr(cfg, "frame_skip") and hasattr(base, "model"):  # BallBalance
        return 1.0 / (cfg.frame_skip * base.model.opt.timestep)
    if hasattr(base, "envs") and hasattr(base.envs[0], "control_timestep"):  # dm_control
        return 1.0 / (base.envs[0].control_timestep() * getattr(cfg, "action_repeat", 1))
    fps = getattr(getattr(base, "_env", None), "metadata", {}).get("render_fps")
    return float(fps) if fps else 30.0


# ---------------------------------------------------------------------------------------- episodes
@dataclass
class Layout:
    """What a replay of this env and algorithm holds (fixed for a recording)."""

    scene: Optional[Scene]
    image_observation: bool  # True: [C, H, W] frames; False: a vector
    frame_stack: int
    observation_names: list[str]
    action_names: list[str]  # discrete: one per action; continuous: one per dimension
    discrete: bool
    value_label: Optional[str]  # what /replay/value holds: "V(s)", "max_a Q(s, a)", "Q(s, a)" or None
    q_values: bool  # /replay/q_values: a bar chart of Q(s, .) (DQN)
    action_probs: bool  # /replay/policy: a bar chart of the policy's action probabilities
    fps: float


@dataclass
class Step:
    observation: np.ndarray  # what the policy was given (frames stacked, as the env hands them)
    scene: Any  # the scene's snapshot before the action
    action: np.ndarray
    reward: float
    value: Optional[float] = None
    q_values: Optional[np.ndarray] = None
    action_probs: Optional[np.ndarray] = None


@dataclass
class Episode:
    index: int
    seed: Optional[int]  # the env was seeded with this just before; None: it went on from the previous episode
    layout: Layout
    steps: list[Step] = field(default_factory=list)
    final_observation: Optional[np.ndarray] = None
    final_scene: Any = None  # None where the env resets itself on done (gymnasium autoreset)
    end: str = ""  # "terminated", "truncated" or "cut at max_steps=N"

    @property
    def episode_return(self) -> float:
        return float(sum(s.reward for s in self.steps))


class ValueProbe:
    """What the algorithm thinks of a state: V(s) from an actor-critic's critic, Q(s, .) from a
    Q-network's "action_value", Q(s, a) from an off-policy actor-critic's critic(s), and the action
    probabilities of a categorical policy ("logits"). Reads the algorithm's modules, never trains."""

    def __init__(self, algo, network_cfg):
        from unified.networks import is_recurrent

        self.state_value = None
        critic = getattr(algo, "critic", None)
        if (critic is not None and "state_value" in getattr(critic, "out_keys", ()) and not is_recurrent(network_cfg)
                and any(True for _ in critic.parameters())):  # a recurrent critic would need its own hidden state
            self.state_value = critic
        self.q_nets = []  # (module, params): DDPG's critic, TD3's / SAC's twin critics (their minimum is used)
        loss = getattr(algo, "loss", None)
        for name in ("value_network", "qvalue_network"):
            net, params = getattr(loss, name, None), getattr(loss, f"{name}_params", None)
            if net is not None and params is not None and "state_action_value" in net.out_keys:
                self.q_nets = [(net, params[i]) for i in range(params.batch_size[0])] if params.batch_size else [(net, params)]

    def __call__(self, td: TensorDictBase) -> tuple[Optional[float], Optional[np.ndarray], Optional[np.ndarray]]:
        """(value, Q-values, action probabilities) of copy 0, after the policy wrote its action."""
        value = q_values = probs = None
        if "action_value" in td.keys():
            q_values = _numpy(td.get("action_value")[0]).astype(np.float64)
            value = float(q_values.max())
        elif self.state_value is not None:
            value = float(self.state_value(td.select(*self.state_value.in_keys).clone()).get("state_value")[0].sum())
        elif self.q_nets:
            qs = []
            for net, params in self.q_nets:
                with params.to_module(net):
                    qs.append(float(net(td.select(*net.in_keys).clone()).get("state_action_value")[0].sum()))
            value = min(qs)
        if "logits" in td.keys():
            probs = _numpy(torch.softmax(td.get("logits")[0].double(), -1))
        return value, q_values, probs

    def label(self, td: TensorDictBase) -> Optional[str]:
        if "action_value" in td.keys():
            return "max_a Q(s, a)"
        if self.state_value is not None:
            return "V(s)"
        if self.q_nets:
            return "Q(s, a)" if len(self.q_nets) == 1 else f"min of {len(self.q_nets)} critics' Q(s, a)"
        return None


def _numpy(x: torch.Tensor) -> np.ndarray:
    return x.detach().cpu().numpy().copy()


class Replayer:
    """Greedy episodes of an algorithm's policy on one env copy, with all a replay draws."""

    def __init__(self, env: EnvBase, algo, env_cfg, network_cfg, seed: int):
        from unified.algorithms.base import is_discrete, num_actions

        self.env, self.algo, self.seed = env, algo, int(seed)
        self.frame_stack = int(getattr(env_cfg, "frame_stack", 1) or 1)
        self.adapter = str(getattr(env_cfg, "adapter", ""))
        self.scene = scene_for(env)
        self.probe = ValueProbe(algo, network_cfg)
        self.discrete = is_discrete(algo.action_spec)
        self.one_hot = isinstance(algo.action_spec, OneHot)
        self.n_actions = num_actions(algo.action_spec)
        self.layout: Optional[Layout] = None
        self.reseed()

    @classmethod
    def build(cls, cfg: DictConfig, algo, device: torch.device, seed: int) -> "Replayer":
        """A replayer on its own single env copy of `cfg.env` (with the policy's transforms)."""
        from unified.envs import make_env
        from unified.experiment import with_policy_transforms

        env = with_policy_transforms(make_env(cfg.env, 1, device, seed), algo.collect_policy)
        return cls(env, algo, cfg.env, cfg.network, seed)

    def reseed(self, seed: Optional[int] = None) -> None:
        """The next episode starts as the first did (training replays: one start state each time)."""
        self.seed = self.seed if seed is None else int(seed)
        self.env.set_seed(self.seed)
        self._seeded = True

    def _layout(self, observation: np.ndarray, td: TensorDictBase) -> Layout:
        image = observation.ndim == 3
        names = OBSERVATION_NAMES.get(self.adapter)
        size = int(np.prod(observation.shape))
        if image or names is None or size != len(names) * self.frame_stack:
            names = [f"obs[{i}]" for i in range(size)] if not image else []
        elif self.frame_stack > 1:  # CatFrames: oldest first
            names = [f"{n}[t-{self.frame_stack - 1 - k}]" if k < self.frame_stack - 1 else n
                     for k in range(self.frame_stack) for n in names]
        actions = ACTION_NAMES.get(self.adapter)
        if not self.discrete or actions is None or len(actions) != self.n_actions:
            actions = [f"action {i}" for i in range(self.n_actions)] if self.discrete else [f"a[{i}]" for i in range(self.n_actions)]
        return Layout(scene=self.scene, image_observation=image, frame_stack=self.frame_stack, observation_names=names,
                      action_names=actions, discrete=self.discrete, value_label=self.probe.label(td),
                      q_values="action_value" in td.keys(), action_probs="logits" in td.keys(), fps=steps_per_second(self.env))

    def episode(self, index: int = 0, max_steps: int = DEFAULT_MAX_STEPS) -> Episode:
        """Plays one episode greedily (dropout off), from wherever the env's generator stands."""
        policy = self.algo.collect_policy
        was_training = policy.training
        policy.eval()
        episode = None
        try:
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                td = self.env.reset()
                for _ in range(max_steps):
                    observation = _numpy(td.get("observation")[0])
                    snapshot = self.scene.snapshot() if self.scene is not None else None
                    td = policy(td)
                    if episode is None:
                        self.layout = self.layout or self._layout(observation, td)
                        episode = Episode(index, self.seed if self._seeded else None, self.layout)
                        self._seeded = False
                    value, q_values, probs = self.probe(td)
                    action = _numpy(td.get("action")[0])
                    if self.one_hot:
                        action = np.asarray(action.argmax(-1))
                    td = self.env.step(td)
                    nxt = td.get("next")
                    episode.steps.append(Step(observation, snapshot, action, float(nxt.get("reward")[0].sum()), value, q_values, probs))
                    if bool(nxt.get("done")[0].any()):
                        episode.end = "terminated" if bool(nxt.get("terminated", nxt.get("done"))[0].any()) else "truncated"
                        break
                    td = step_mdp(td)
                else:
                    episode.end = f"cut at max_steps={max_steps}"
                    nxt = td  # after step_mdp: the state the next action would see
                episode.final_observation = _numpy(nxt.get("observation")[0])
                if self.scene is not None and (self.scene.survives_done or episode.end.startswith("cut")):
                    episode.final_scene = self.scene.snapshot()
        finally:
            policy.train(was_training)
        return episode


# ---------------------------------------------------------------------------------------- drawing
def observation_image(observation: np.ndarray, frame_stack: int) -> np.ndarray:
    """[C, H, W] (frame_stack frames of C / frame_stack channels each) -> one image, the frames side
    by side, oldest on the left, a grey column between them."""
    c = observation.shape[0]
    per = c // frame_stack if frame_stack > 0 and c % frame_stack == 0 else c
    if per not in (1, 3):
        per = 1  # channels that are not grey or RGB frames: each channel on its own
    frames = [observation[i : i + per].transpose(1, 2, 0) for i in range(0, c, per)]
    if len(frames) > 1:
        gap = np.full((frames[0].shape[0], 2, per), 128 if observation.dtype == np.uint8 else 0.5, dtype=observation.dtype)
        frames = [part for f in frames for part in (f, gap)][:-1]
    image = np.concatenate(frames, axis=1)
    return image[..., 0] if per == 1 else image


def log_static(rec: rr.RecordingStream, layout: Layout) -> None:
    """What never changes: series names, and the scene's fixed geometry."""
    rec.log(f"{ROOT}/action", rr.SeriesLines(names=["action"] if layout.discrete else layout.action_names), static=True)
    rec.log(f"{ROOT}/reward", rr.SeriesLines(names=["reward"]), static=True)
    rec.log(f"{ROOT}/return", rr.SeriesLines(names=["return so far"]), static=True)
    if layout.value_label:
        rec.log(f"{ROOT}/value", rr.SeriesLines(names=[layout.value_label]), static=True)
    if not layout.image_observation:
        rec.log(f"{ROOT}/observation/values", rr.SeriesLines(names=layout.observation_names), static=True)
    if layout.scene is not None:
        layout.scene.log_static(rec, f"{ROOT}/scene")


def draw_episode(rec: rr.RecordingStream, episode: Episode, first_step: int = 0, times: Optional[dict[str, float]] = None) -> int:
    """Logs `episode` on the `step` timeline from `first_step` on (its T actions at first_step ..
    first_step + T - 1, the state it ended in at first_step + T) and on `episode` (its index);
    `times` adds fixed points on other timelines (training: frames, train_time). Returns the next
    free step. The recording's time context is cleared afterwards."""
    layout, fixed = episode.layout, dict(times or {})

    def at(step: int) -> None:
        rec.set_time("step", sequence=step)
        rec.set_time("episode", sequence=episode.index)
        for name, value in fixed.items():
            if name == "train_time":
                rec.set_time(name, duration=float(value))
            else:
                rec.set_time(name, sequence=int(value))

    def state(observation: np.ndarray, snapshot: Any) -> None:
        if layout.image_observation:
            rec.log(f"{ROOT}/observation/image", rr.Image(observation_image(observation, layout.frame_stack)))
        else:
            flat = observation.reshape(-1).astype(np.float64)
            rec.log(f"{ROOT}/observation/bars", rr.BarChart(flat))
            rec.log(f"{ROOT}/observation/values", rr.Scalars(flat))
        if snapshot is not None:
            layout.scene.draw(rec, f"{ROOT}/scene", snapshot)

    where = "".join(f", {k}={v:.1f}" if k == "train_time" else f", {k}={int(v)}" for k, v in fixed.items())
    at(first_step)
    start = f"env seeded with {episode.seed}" if episode.seed is not None else "where the previous one left the env"
    rec.log(f"{ROOT}/events", rr.TextLog(f"episode {episode.index} starts ({start}{where})", level=rr.TextLogLevel.INFO))
    running = 0.0
    for t, step in enumerate(episode.steps):
        at(first_step + t)
        state(step.observation, step.scene)
        action = np.asarray(step.action, dtype=np.float64).reshape(-1)
        rec.log(f"{ROOT}/action", rr.Scalars(action))
        running += step.reward
        rec.log(f"{ROOT}/reward", rr.Scalars(step.reward))
        rec.log(f"{ROOT}/return", rr.Scalars(running))
        if step.value is not None:
            rec.log(f"{ROOT}/value", rr.Scalars(step.value))
        if step.q_values is not None:
            rec.log(f"{ROOT}/q_values", rr.BarChart(step.q_values))
        if step.action_probs is not None:
            rec.log(f"{ROOT}/policy", rr.BarChart(step.action_probs))
    end = first_step + len(episode.steps)
    at(end)
    state(episode.final_observation, episode.final_scene)
    level = rr.TextLogLevel.WARN if episode.end.startswith("cut") else rr.TextLogLevel.INFO
    rec.log(f"{ROOT}/events", rr.TextLog(f"episode {episode.index} ends ({episode.end}) after {len(episode.steps)} steps: "
                                         f"return {episode.episode_return:.3f}", level=level))
    rec.reset_time()
    return end + 1


def replay_views(layout: Layout) -> rrb.Container:
    """The views of a replay: scene and observation on the left, the numbers on the right."""
    left = []
    if layout.scene is not None:
        left.append(layout.scene.view(f"/{ROOT}/scene"))
    if layout.image_observation:
        frames = " (stacked frames, oldest left)" if layout.frame_stack > 1 else ""
        left.append(rrb.Spatial2DView(origin=f"/{ROOT}/observation", name=f"Observation{frames}"))
    else:
        left.append(rrb.Vertical(rrb.BarChartView(origin=f"/{ROOT}/observation/bars", name="Observation"),
                                 rrb.TimeSeriesView(origin=f"/{ROOT}/observation/values", name="Observation over time")))
    right = [rrb.TimeSeriesView(origin=f"/{ROOT}/return", name="Return so far"),
             rrb.TimeSeriesView(origin=f"/{ROOT}/reward", name="Reward")]
    if layout.value_label:
        right.append(rrb.TimeSeriesView(origin=f"/{ROOT}/value", name=f"Value estimate: {layout.value_label}"))
    action = "Action (" + ", ".join(f"{i} {n}" for i, n in enumerate(layout.action_names)) + ")" if layout.discrete else "Action"
    right.append(rrb.TimeSeriesView(origin=f"/{ROOT}/action", name=action))
    if layout.q_values:
        right.append(rrb.BarChartView(origin=f"/{ROOT}/q_values", name="Q(s, a) per action"))
    if layout.action_probs:
        right.append(rrb.BarChartView(origin=f"/{ROOT}/policy", name="Policy: action probabilities"))
    right.append(rrb.TextLogView(origin=f"/{ROOT}/events", name="Episodes"))
    return rrb.Horizontal(rrb.Vertical(*left), rrb.Vertical(*right), column_shares=[3, 2], name="Replay")


def replay_blueprint(layout: Layout) -> rrb.Blueprint:
    return rrb.Blueprint(
        replay_views(layout),
        rrb.TimePanel(timeline="step", fps=layout.fps, play_state="playing", loop_mode="all"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


# ---------------------------------------------------------------------------------------- the CLI
def locate(source: str | Path) -> tuple[Path, Path]:
    """(run folder, checkpoint folder) of a run folder or a checkpoints/ckpt_* folder."""
    from unified import checkpoint as ckpt

    path = Path(source).expanduser()
    fix = "pass a run folder (it holds config.yaml and checkpoints/) or one of its checkpoints/ckpt_* folders"
    if not path.exists():
        raise UserError(f"{source}: no such file or folder; {fix}")
    if not path.is_dir():
        raise UserError(f"{source} is a file; {fix}")
    run_dir = path.parent.parent if (path / "meta.json").is_file() else path
    if not (run_dir / "config.yaml").is_file():
        raise UserError(f"{run_dir} holds no config.yaml, so it is not a unified run; {fix}")
    if not (path / "meta.json").is_file() and not (run_dir / "checkpoints" / ckpt.LATEST).is_file():
        raise UserError(f"{run_dir} holds no checkpoint (checkpoints/latest is missing); train it first, or pass a checkpoints/ckpt_* folder")
    return run_dir, ckpt.find_checkpoint(path)


def load_run_config(run_dir: Path) -> DictConfig:
    """The run's config.yaml on today's schemas (new fields get their defaults, types are checked)."""
    from unified.algorithms import ALGORITHMS
    from unified.config import Config
    from unified.envs import ENVS
    from unified.networks import NETWORKS
    from unified.safe_io import read_run_config

    path = run_dir / "config.yaml"
    raw = read_run_config(path, fix="pass a run folder with an intact config.yaml")  # plain YAML only: no tag runs code
    if not isinstance(raw, DictConfig) or any(not isinstance(raw.get(k), DictConfig) for k in ("env", "algo", "network")):
        raise UserError(f"{path} is not a unified run config (no env, algo and network sections); pass a folder unified-run wrote")
    try:
        typed = {"env": OmegaConf.merge(OmegaConf.structured(ENVS[raw.env.adapter].config), raw.env),
                 "algo": OmegaConf.merge(OmegaConf.structured(ALGORITHMS[raw.algo.name].config), raw.algo),
                 "network": OmegaConf.merge(OmegaConf.structured(NETWORKS[raw.network.name].config), raw.network)}
        cfg = OmegaConf.merge(OmegaConf.structured(Config), {k: v for k, v in raw.items() if k not in typed})
        for key, value in typed.items():
            cfg[key] = value
    except (OmegaConfBaseException, TypeError, ValueError) as err:  # TypeError: e.g. a list where a name belongs
        line = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise UserError(f"{path} does not fit this version of unified ({line}); replay it with the version that trained it") from None
    return cfg


def output_path(run_dir: Path, out: Optional[str]) -> Path:
    """out=FILE as given (refused if it exists), or <run>/replay.rrd, replay_1.rrd, ... (the first free one)."""
    if out is not None:
        path = Path(out).expanduser()
        if path.suffix != ".rrd":
            raise UserError(f"out={out}: a Rerun recording's name ends in .rrd; pass out=FILE.rrd")
        if path.exists():
            raise UserError(f"out={out} already exists and replays never overwrite; pass another out=FILE.rrd or remove it")
        if not path.parent.is_dir():
            raise UserError(f"out={out}: folder {path.parent} does not exist; create it or pass another out=FILE.rrd")
        return path
    path, n = run_dir / "replay.rrd", 0
    while path.exists():
        n += 1
        path = run_dir / f"replay_{n}.rrd"
    return path


def replay(source: str | Path, episodes: int = 1, out: Optional[str] = None, seed: Optional[int] = None,
           max_steps: int = DEFAULT_MAX_STEPS) -> tuple[Path, list[Episode]]:
    """Replays the policy of a run folder or checkpoint folder into a new .rrd; returns it and the episodes."""
    from unified.experiment import EVAL_SEED_OFFSET, Experiment

    if episodes < 1 or max_steps < 1:
        raise UserError(f"episodes={episodes} and max_steps={max_steps} must be positive; pass values above 0")
    run_dir, checkpoint = locate(source)
    cfg = load_run_config(run_dir)
    cfg.device, cfg.env.num_envs, cfg.env.eval_num_envs = "cpu", 1, 1  # one copy each: only the replay env is used
    path = output_path(run_dir, out)
    experiment = Experiment(cfg, run_dir)  # env, algorithm and the checks unified-run makes
    experiment.load_weights(str(checkpoint), full=False)
    seed = cfg.seed + EVAL_SEED_OFFSET if seed is None else int(seed)  # the evaluation's start states by default
    replayer = Replayer.build(cfg, experiment.algo, experiment.device, seed)

    played = [replayer.episode(0, max_steps)]
    rec = rr.RecordingStream("unified-replay", recording_id=f"{run_dir.name}/{checkpoint.name}")
    rec.save(path, default_blueprint=replay_blueprint(played[0].layout))
    try:
        # (temporal, at the first step: a static row would hide every later one of this entity)
        rec.set_time("step", sequence=0)
        rec.set_time("episode", sequence=0)
        rec.log(f"{ROOT}/events", rr.TextLog(f"replay of {checkpoint} ({cfg.env.name}, {cfg.algo.name}, {cfg.network.name}): "
                                             f"{episodes} greedy episode(s)"))
        rec.reset_time()
        log_static(rec, played[0].layout)
        step = draw_episode(rec, played[0])
        for index in range(1, episodes):
            played.append(replayer.episode(index, max_steps))
            step = draw_episode(rec, played[-1], step)
    finally:
        rec.flush()
        rec.disconnect()
        replayer.env.close()
    return path, played


def parse_args(argv: list[str]) -> tuple[str, dict[str, Any]]:
    types = {"episodes": int, "out": str, "seed": int, "max_steps": int}
    source, options = None, {}
    for arg in argv:
        key, eq, value = arg.partition("=")
        if eq and key in types:
            try:
                options[key] = types[key](value)
            except ValueError:
                raise UserError(f"{key}={value}: expected an integer; e.g. {key}=3") from None
        elif eq and not Path(arg).exists():
            raise UserError(f"unknown option {key}={value}; options: {', '.join(f'{k}=' for k in types)} ({USAGE})")
        elif source is None:
            source = arg
        else:
            raise UserError(f"one run folder or checkpoint at a time (got {source} and {arg}); {USAGE}")
    if source is None:
        raise UserError(f"no run folder given; {USAGE}")
    return source, options


def main(argv: Optional[list[str]] = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        print(HELP)
        return
    try:
        source, options = parse_args(argv)
        path, played = replay(source, **options)
    except UserError as err:
        print(f"unified-replay: error: {err}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("unified-replay: interrupted", file=sys.stderr)
        sys.exit(130)
    for ep in played:
        print(f"episode {ep.index}: {len(ep.steps)} steps, return {ep.episode_return:.3f} ({ep.end})")
    print(f"replay: {path}\nopen it with: rerun {path}")


if __name__ == "__main__":
    main()
