"""Any gymnasium env id (`env=gym env.id=...`), several copies stepped in one call; state or pixels.

TorchRL's default GymEnv path pays a large per-step cost (spec checks, TensorDicts) on every
call; one `gymnasium.make_vec(..., vectorization_mode="sync")` under `GymWrapper` amortises it over
all copies without a process per env (on 2 cores, processes are slower than one). TorchRL needs the
SAME_STEP autoreset mode.

Pixels (`env.pixels=true`): each copy renders with render_mode="rgb_array" (gymnasium's
AddRenderObservation), and TorchRL transforms turn the batch of HxWx3 frames into "observation"
uint8 [C, size, size]: ToTensorImage (channels first), GrayScale, then ResizeImage. MuJoCo envs
render at the target size directly (their width/height arguments), so nothing is resized there,
and without shadows or reflections unless `env.render_shadows=true`: the software GL of these
machines (Mesa llvmpipe) draws shadows slowly, many times a frame's cost without them.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless; gymnasium reads it when a MuJoCo env first renders

from dataclasses import dataclass, field
from functools import partial
from typing import Any, Callable, Optional, Sequence

import gymnasium
import numpy as np
import torch
import torch.nn.functional as F
from gymnasium.wrappers import AddRenderObservation
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, TensorSpec, Unbounded
from torchrl.envs import (
    Compose,
    DoubleToFloat,
    EnvBase,
    GrayScale,
    GymWrapper,
    ObservationTransform,
    ToTensorImage,
    TransformedEnv,
)
from torchrl.envs.libs.gym import _gym_to_torchrl_spec_transform
from torchrl.envs.transforms.transforms import _apply_to_composite
from torchrl.envs.transforms.utils import _set_missing_tolerance

from unified.common.errors import UserError
from unified.config.settings import positive
from unified.envs.base import (
    ENVS,
    CartPoleSceneSpec,
    EnvConfig,
    InexactState,
    MujocoSceneSpec,
    SceneSpec,
    copy_mujoco_positions,
    decode,
    encode,
    is_stateless,
    load_mujoco_state,
    load_object_state,
    mujoco_state,
    object_state,
    register_scene_handler,
    register_state_handler,
)

# entry-point packages whose envs take `width`/`height` render arguments (MujocoEnv, MujocoRobotEnv)
SIZED_RENDERERS = ("gymnasium.envs.mujoco", "gymnasium_robotics")


@dataclass
class GymConfig(EnvConfig):
    name: str = "gym"
    adapter: str = "gym"
    id: str = "CartPole-v1"  # any registered gymnasium id
    kwargs: dict[str, Any] = field(default_factory=dict)  # passed to gymnasium.make
    pixels: bool = False  # observe rendered frames (render_mode="rgb_array") instead of the state
    image_size: int = positive(84, high=8192)  # pixels: height and width of the observed image
    grayscale: bool = True  # pixels: one luminance channel; false keeps 3 (RGB)
    render_shadows: bool = (
        False  # pixels, MuJoCo envs: keep shadows and reflections (much slower frames with software GL)
    )


class ResizeImage(ObservationTransform):
    """Resizes [..., C, H, W] images to [..., C, size, size] (antialiased bilinear), keeping the dtype.

    TorchRL's own Resize needs torchvision, which this project does not install; this is the same
    thing on torch.nn.functional.interpolate.
    """

    def __init__(self, size: int, in_keys: Sequence[str] = ("observation",)):
        super().__init__(in_keys=list(in_keys), out_keys=list(in_keys))
        self.size = int(size)

    def _apply_transform(self, image: torch.Tensor) -> torch.Tensor:
        if tuple(image.shape[-2:]) == (self.size, self.size):
            return image
        batch = image.shape[:-3]
        x = image.reshape(-1, *image.shape[-3:]).float()
        x = F.interpolate(x, size=(self.size, self.size), mode="bilinear", antialias=True, align_corners=False)
        if not image.dtype.is_floating_point:
            x = x.round().clamp(0, 255)  # back to whole intensities before the integer cast
        return x.to(image.dtype).reshape(*batch, *x.shape[-3:])

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        with _set_missing_tolerance(self, True):
            return self._call(tensordict_reset)

    @_apply_to_composite
    def transform_observation_spec(self, spec: TensorSpec) -> TensorSpec:
        shape = (*spec.shape[:-2], self.size, self.size)
        return Bounded(0, 255, shape=shape, dtype=spec.dtype, device=spec.device)


def image_transforms(size: int, grayscale: bool) -> Compose:
    """uint8 [..., H, W, 3] frames under "observation" -> uint8 [..., C, size, size] (C = 1 or 3)."""
    steps = [ToTensorImage(from_int=False, dtype=torch.uint8, in_keys=["observation"])]  # HWC -> CHW, no scaling
    if grayscale:
        steps.append(GrayScale(in_keys=["observation"]))
    steps.append(ResizeImage(size, in_keys=["observation"]))
    return Compose(*steps)


def register_ale_envs(asked_by: str) -> None:
    """Registers ale-py's `ALE/...` ids with gymnasium (they resolve only after this), or a UserError."""
    try:
        import ale_py
    except ImportError:
        raise UserError(
            f'{asked_by} needs ale-py, which is not installed; pip install -e ".[atari]" (its wheel carries the ROMs)'
        ) from None
    gymnasium.register_envs(ale_py)


def make_vector_env(
    env_id: str,
    num_envs: int,
    kwargs: dict[str, Any],
    max_steps: Optional[int],
    wrappers: Sequence[Callable] = (),
) -> gymnasium.vector.VectorEnv:
    """`num_envs` copies of `env_id` in one sync vector env with TorchRL's SAME_STEP autoreset."""
    kwargs = dict(kwargs)
    if env_id.startswith(("ALE/", "ale_py:")):
        register_ale_envs(f"env.id={env_id}")
    if max_steps is not None:
        kwargs["max_episode_steps"] = max_steps
    try:
        return gymnasium.make_vec(
            env_id,
            num_envs=num_envs,
            vectorization_mode="sync",
            vector_kwargs={"autoreset_mode": gymnasium.vector.AutoresetMode.SAME_STEP},
            wrappers=list(wrappers) or None,
            **kwargs,
        )
    except gymnasium.error.UnregisteredEnv as err:
        raise UserError(f"env.id={env_id!r}: {err}; pass a registered gymnasium id") from None
    except gymnasium.error.DependencyNotInstalled as err:
        raise UserError(f"env.id={env_id!r} needs a package that is not installed: {err}") from None
    except gymnasium.error.Error as err:
        raise UserError(f"env.id={env_id!r}: {err}") from None


def plain_lighting(env: gymnasium.Env) -> gymnasium.Env:
    """Turns off a MuJoCo env's shadows and reflections (a model edit: the renderer reads them each frame)."""
    model = env.unwrapped.model
    model.light_castshadow[:] = 0
    model.mat_reflectance[:] = 0
    return env


def _renders_at_size(env_id: str) -> bool:
    try:
        entry_point = gymnasium.spec(env_id).entry_point
    except gymnasium.error.Error:
        return False  # make_vector_env reports the unknown id
    return isinstance(entry_point, str) and entry_point.startswith(SIZED_RENDERERS)


class VectorGymEnv(EnvBase):
    """A gymnasium sync vector env (SAME_STEP autoreset) with a Box observation and a Box or Discrete
    action, as a TorchRL env whose step costs little more than the vector env's own. Written by hand:
    TorchRL's GymWrapper reads every info key into a TensorDict and swaps autoreset observations
    through VecGymEnvTransform on each step, several times the simulator's cost for a few copies.

    Its data are GymWrapper's: "observation" (float64 observed as float32), "action" (an index for
    Discrete), "reward", "done", "terminated", "truncated" (info keys are not read). A step that ends a
    copy's episode returns that episode's last observation, and the vector env's first observation of
    the next episode waits for the partial reset that follows (the collector's, in the same call)."""

    def __init__(self, vec: gymnasium.vector.VectorEnv, device: torch.device):
        super().__init__(device=device, batch_size=torch.Size([vec.num_envs]))
        self._env = vec  # the name GymWrapper gives it: the state and scene handlers below read both
        n = vec.num_envs
        obs = _gym_to_torchrl_spec_transform(
            vec.single_observation_space, device=device, categorical_action_encoding=True
        )
        if obs.dtype == torch.float64 or (obs.dtype == torch.uint8 and len(obs.shape) == 1):
            obs = obs.to(torch.float32)  # networks are float32 (byte vectors too: Atari's RAM; images stay uint8)
        action = _gym_to_torchrl_spec_transform(
            vec.single_action_space, device=device, categorical_action_encoding=True
        )
        self.observation_spec = Composite(observation=obs.expand(n, *obs.shape), shape=(n,), device=device)
        self.action_spec = action.expand(n, *action.shape)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=device)
        flag = Categorical(2, shape=(n, 1), dtype=torch.bool, device=device)
        self.done_spec = Composite(
            done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=(n,), device=device
        )
        self._obs_dtype = obs.dtype
        self._pending: Optional[np.ndarray] = None  # the step's observations, episodes begun inside it included

    def _tensor(self, array: np.ndarray, dtype: torch.dtype) -> torch.Tensor:
        return torch.from_numpy(np.asarray(array)).to(
            device=self.device, dtype=dtype
        )  # the vector env hands out copies

    def _out(self, values: dict) -> TensorDictBase:
        return TensorDict._new_unsafe(
            values, batch_size=self.batch_size, device=self.device
        )  # the specs' shapes and dtypes

    def _step_flags(self, reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray) -> dict:
        """A step's reward and its done / terminated / truncated flags, [N, 1] each as the specs say."""
        n = self.batch_size[0]
        return {
            "reward": self._tensor(reward, torch.float32).view(n, 1),
            "done": self._tensor(terminated | truncated, torch.bool).view(n, 1),
            "terminated": self._tensor(terminated, torch.bool).view(n, 1),
            "truncated": self._tensor(truncated, torch.bool).view(n, 1),
        }

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").detach().cpu().numpy()
        obs, reward, terminated, truncated, info = self._env.step(action)
        done = terminated | truncated
        if done.any():
            self._pending = obs
            obs = obs.copy()
            final = info["final_obs"]
            for i in np.flatnonzero(done):
                obs[i] = final[i]
        return self._out(
            {"observation": self._tensor(obs, self._obs_dtype), **self._step_flags(reward, terminated, truncated)}
        )

    def _reset(self, tensordict: Optional[TensorDictBase] = None, **kwargs) -> TensorDictBase:
        partial = tensordict is not None and "_reset" in tensordict.keys() and self._pending is not None
        obs, self._pending = (self._pending, None) if partial else (self._env.reset(**kwargs)[0], None)
        zeros = torch.zeros(self.batch_size[0], 1, dtype=torch.bool, device=self.device)
        return self._out(
            {
                "observation": self._tensor(obs, self._obs_dtype),
                "done": zeros,
                "terminated": zeros.clone(),
                "truncated": zeros.clone(),
            }
        )

    def _set_seed(self, seed: Optional[int]) -> None:
        self._pending = None
        self._env.reset(seed=seed)  # as GymWrapper: the vector env seeds its copies at a reset


def lean_vector_env(vec: gymnasium.vector.VectorEnv) -> bool:
    """Whether `VectorGymEnv` takes this vector env (else GymWrapper does)."""
    spaces = gymnasium.spaces
    return (
        isinstance(vec, gymnasium.vector.SyncVectorEnv)
        and vec.autoreset_mode == gymnasium.vector.AutoresetMode.SAME_STEP
        and type(vec.single_observation_space) is spaces.Box
        and type(vec.single_action_space) in (spaces.Box, spaces.Discrete)
    )


def wrap_vector_env(vec: gymnasium.vector.VectorEnv, device: torch.device) -> EnvBase:
    """TorchRL's GymWrapper over a vector env, with a float32 "observation" (networks are float32;
    MuJoCo envs such as HalfCheetah-v5 observe float64). Box observations, Box or Discrete actions:
    unified's lean `VectorGymEnv` instead, with the same data."""
    if lean_vector_env(vec):
        return VectorGymEnv(vec, device)
    env = GymWrapper(vec, categorical_action_encoding=True, device=device)  # a TransformedEnv already
    if env.observation_spec["observation"].dtype == torch.float64:
        env = TransformedEnv(env, DoubleToFloat(in_keys=["observation"]), auto_unwrap=True)
    return env


def _refuse_raw_atari(cfg: GymConfig) -> None:
    """ALE ids observe raw 210x160 RGB screens with none of the standard wrappers: env=atari has them."""
    if cfg.id.startswith(("ALE/", "ale_py:")) and not cfg.pixels and cfg.kwargs.get("obs_type", "rgb") != "ram":
        game = cfg.id.split("/")[-1].split("-")[0]
        raise UserError(
            f"env.id={cfg.id}: raw 210x160 RGB screens without the standard Atari wrappers; use env=atari "
            f"env.game={game} (noop reset, frame skip 4, 84x84 grayscale, frame stack 4), or +env.kwargs.obs_type=ram"
        )


@ENVS.register("gym", config=GymConfig)
def build_gym(cfg: GymConfig, num_envs: int, device: torch.device) -> EnvBase:
    _refuse_raw_atari(cfg)
    if not cfg.pixels:
        return wrap_vector_env(make_vector_env(cfg.id, num_envs, cfg.kwargs, cfg.max_steps), device)

    kwargs = {"render_mode": "rgb_array", **cfg.kwargs}
    wrappers = []
    if _renders_at_size(cfg.id):
        kwargs.setdefault("width", cfg.image_size)
        kwargs.setdefault("height", cfg.image_size)
        if not cfg.render_shadows:
            wrappers.append(plain_lighting)
    # each copy's observation becomes its rendered frame, so autoreset keeps frames and episodes in step
    wrappers.append(partial(AddRenderObservation, render_only=True))
    env = wrap_vector_env(make_vector_env(cfg.id, num_envs, kwargs, cfg.max_steps, wrappers=wrappers), device)
    return TransformedEnv(env, image_transforms(cfg.image_size, cfg.grayscale), auto_unwrap=True)


# ------------------------------------------------------------------ exact resume (unified.envs.base.env_state)
# modules whose objects, found as attributes of a gymnasium env, hold no simulation state: spaces,
# specs, a maze's fixed layout, MuJoCo name tables
STATELESS_MODULES = (
    "gymnasium.spaces",
    "gymnasium.envs.registration",
    "gymnasium_robotics.envs.maze.maze",
    "gymnasium_robotics.utils.mujoco_utils",
    "pygame",
)


def _layers(env: gymnasium.Env) -> list[gymnasium.Env]:
    """A sub-env's wrappers, outermost first, then the env they wrap."""
    layers = [env]
    while isinstance(layers[-1], gymnasium.Wrapper):
        layers.append(layers[-1].env)
    return layers


def _gym_object_state(obj, where: str, skip=()) -> dict:
    """One gymnasium env, wrapper or vector env: its plain attributes (arrays, counters, np_random),
    its MuJoCo simulation, and the envs it holds (PointMaze's point_env)."""
    import mujoco

    attrs, objects = object_state(obj, skip)
    state = {"type": type(obj).__name__, "attrs": attrs, "nested": {}}
    if isinstance(objects.get("model"), mujoco.MjModel) and isinstance(objects.get("data"), mujoco.MjData):
        state["mujoco"] = mujoco_state(objects.pop("model"), objects.pop("data"))
    for name, value in objects.items():
        if isinstance(value, gymnasium.Env):
            state["nested"][name] = _gym_object_state(value, f"{where}.{name}")
        elif type(value).__name__ == "MujocoRenderer" and type(value).__module__.startswith("gymnasium.envs.mujoco"):
            state.setdefault("renderers", {})[name] = _renderer_state(value)
        elif type(value).__name__ == "ALEInterface" and type(value).__module__.startswith("ale_py"):
            if value.getFloat("repeat_action_probability") > 0:
                raise InexactState(
                    f"{where}.{name}: ALE's saved state leaves out the last action, which sticky actions repeat"
                )
            # the emulator, its random generator included, as ALE's own serialised bytes
            serialized = value.cloneState(include_rng=True).serialize()
            state.setdefault("ale", {})[name] = torch.frombuffer(bytearray(serialized), dtype=torch.uint8)
        elif not (is_stateless(value) or type(value).__module__.startswith(STATELESS_MODULES)):
            raise InexactState(
                f"{where}.{name} is a {type(value).__module__}.{type(value).__qualname__}, whose state cannot be saved"
            )
    return state


def _load_gym_object_state(obj, state: dict) -> None:
    if type(obj).__name__ != state["type"]:
        raise ValueError(f"env state of a {state['type']}; this env has a {type(obj).__name__} there")
    load_object_state(obj, state["attrs"])
    for name, nested in state["nested"].items():
        _load_gym_object_state(getattr(obj, name), nested)
    for name, renderer in state.get("renderers", {}).items():
        _load_renderer_state(getattr(obj, name), renderer)
    for name, serialized in state.get("ale", {}).items():
        import ale_py

        getattr(obj, name).restoreState(ale_py.ALEState(bytes(serialized.numpy())))
    if "mujoco" in state:  # last: arrays viewing the MjData then read the restored values
        load_mujoco_state(obj.model, obj.data, state["mujoco"])


def _renderer_state(renderer) -> dict:
    """Each viewer's camera: a free camera looks at where the bodies were when it was first made."""
    return {
        mode: {
            name: encode(getattr(viewer.cam, name))
            for name in dir(viewer.cam)
            if not name.startswith("_") and isinstance(getattr(viewer.cam, name), (int, float, np.ndarray))
        }
        for mode, viewer in renderer._viewers.items()
    }


def _load_renderer_state(renderer, state: dict) -> None:
    for mode, camera in state.items():
        cam = renderer._get_viewer(mode).cam  # made now if this env has not rendered yet
        for name, value in camera.items():
            if isinstance(getattr(cam, name), np.ndarray):
                getattr(cam, name)[...] = decode(value)
            else:
                setattr(cam, name, decode(value))


def _gym_wrapper_state(env: GymWrapper) -> dict:
    """The sync vector env's bookkeeping, then every copy's wrappers (TimeLimit's step count, ...)
    and env (classic-control `state`, MuJoCo simulation, np_random)."""
    vec = env._env
    if not isinstance(vec, gymnasium.vector.SyncVectorEnv):
        raise InexactState(f"a {type(vec).__name__} runs its envs where their state cannot be read")
    copies = [
        [
            _gym_object_state(layer, f"{_env_id(sub)} copy {i} {type(layer).__name__}", skip=("env",))
            for layer in _layers(sub)
        ]
        for i, sub in enumerate(vec.envs)
    ]
    return {"vector": _gym_object_state(vec, f"{vec}", skip=("envs", "env_fns")), "envs": copies}


def _load_gym_wrapper_state(env: GymWrapper, state: dict) -> None:
    vec = env._env
    if len(state["envs"]) != vec.num_envs:
        raise ValueError(f"env state of {len(state['envs'])} gymnasium envs; this env has {vec.num_envs}")
    _load_gym_object_state(vec, state["vector"])
    for sub, saved in zip(vec.envs, state["envs"]):
        layers = _layers(sub)
        if len(layers) != len(saved):
            raise ValueError(
                f"env state of {[s['type'] for s in saved]}; this env has {[type(layer).__name__ for layer in layers]}"
            )
        for layer, layer_state in zip(layers, saved):
            _load_gym_object_state(layer, layer_state)


def _env_id(env: gymnasium.Env) -> str:
    return env.spec.id if env.spec is not None else type(env.unwrapped).__name__


register_state_handler(GymWrapper, _gym_wrapper_state, _load_gym_wrapper_state)
register_state_handler(VectorGymEnv, _gym_wrapper_state, _load_gym_wrapper_state)


def _gym_wrapper_scene(env: GymWrapper) -> Optional[SceneSpec]:
    """Replays: gymnasium's MuJoCo envs (robotics too) in 3D, its CartPole as a cart and pole, others not at all."""
    import mujoco
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv as GymCartPole

    single = env._env.envs[0].unwrapped if hasattr(env._env, "envs") else env._env.unwrapped
    # after a step that ends an episode the vector env has already reset this copy (SAME_STEP autoreset)
    if isinstance(getattr(single, "model", None), mujoco.MjModel) and isinstance(
        getattr(single, "data", None), mujoco.MjData
    ):
        return MujocoSceneSpec(single.model, copy_mujoco_positions(single.data), survives_done=False)
    if isinstance(single, GymCartPole):
        return CartPoleSceneSpec(
            lambda: (single.state[0], single.state[2]), single.length, single.x_threshold, survives_done=False
        )
    return None


register_scene_handler(GymWrapper, _gym_wrapper_scene)
register_scene_handler(VectorGymEnv, _gym_wrapper_scene)
