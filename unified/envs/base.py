"""What every env adapter shares: its config fields and the transforms applied on top of it.

An adapter is a function `build(cfg, num_envs, device) -> EnvBase` registered in `ENVS` with its
config dataclass (a subclass of `EnvConfig`). The batch size of the returned env is `[num_envs]`
(observations live under the key "observation": a float vector, or a uint8 image [C, H, W]; a goal env keeps
its dict, one key per entry, and names the policy's in `policy_keys`).
"""

from __future__ import annotations

import enum
import functools
import threading
import types
from dataclasses import dataclass
from typing import Any, Callable, Optional, Union

import numpy as np
import torch
from omegaconf import MISSING, DictConfig, OmegaConf
from torch.nn.parameter import UninitializedBuffer
from torchrl.envs import CatFrames, EnvBase, TransformedEnv

from unified.common.errors import UserError
from unified.common.registry import Registry
from unified.config.settings import positive
from unified.loop.state import tensordict_from_items, tensordict_items

# a bool entry of envs whose "done" ends less than a whole episode (Atari's life loss, for training): the end of
# the whole game, which the training metrics count episodes and returns by
GAME_OVER = "game_over"

EnvBuilder = Callable[["EnvConfig", int, torch.device], EnvBase]
ENVS: Registry[EnvBuilder] = Registry("env")


@dataclass
class EnvConfig:
    name: str = MISSING  # the option's name, shown in run folders and tables
    adapter: str = MISSING  # the env family that builds it (a key of ENVS)
    num_envs: int = positive(8, high=65536)  # independent envs stepped together in one call (training)
    eval_num_envs: int = positive(1, high=65536)  # envs in the evaluation rollout (thesis: one)
    frame_stack: int = positive(1, high=1024)  # observations stacked along the feature (vector) or channel (image) axis
    max_steps: Optional[int] = positive(None, example=1000)  # episode step limit; None keeps the env's own
    normalize_obs: bool = False  # running mean/std of observations, SB3 VecNormalize's (unified.envs.normalization)
    normalize_reward: bool = False  # rewards over the running std of discounted returns (gamma: the algorithm's)


def make_env(
    cfg: EnvConfig,
    num_envs: int,
    device: torch.device,
    seed: int,
    gamma: float = 0.99,
    statistics=None,
    training: bool = True,
) -> EnvBase:
    """Builds the env of `cfg` with `num_envs` copies, frame stacking and normalisation applied, seeded.

    gamma: the discount of env.normalize_reward's returns. statistics: a training env's Normalization whose
    statistics this env reads, frozen (evaluation, replays); its rewards are then left as they are.
    training=False: the env family's evaluation protocol (`evaluation_protocol`)."""
    if isinstance(cfg, DictConfig) and OmegaConf.get_type(cfg) not in (dict, None):
        # the schema's dataclass itself: envs read their config on every step,
        # and a DictConfig's attribute access is slow
        cfg = OmegaConf.to_object(cfg)
    env = ENVS[cfg.adapter].target(cfg, num_envs, device)
    if not training:
        evaluation_protocol(env)
    if cfg.frame_stack > 1:
        is_image = len(env.observation_spec["observation"].shape) - len(env.batch_size) == 3
        env = TransformedEnv(env, CatFrames(N=cfg.frame_stack, dim=-3 if is_image else -1, in_keys=["observation"]))
    if cfg.normalize_obs or cfg.normalize_reward:
        from unified.envs.normalization import Normalization

        if cfg.normalize_obs and is_pixel_env(env):
            raise UserError(
                f"env.normalize_obs=true: env={cfg.name} has image observations; "
                "pass env.normalize_obs=false (networks scale images themselves)"
            )
        env = TransformedEnv(
            env,
            Normalization(
                tuple(env.observation_spec["observation"].shape[len(env.batch_size) :]),  # a dict env's "observation"
                num_envs,
                cfg.normalize_obs,
                cfg.normalize_reward,
                gamma,
                source=statistics,
            ),
        )
    env.set_seed(seed)
    return env


def evaluation_protocol(env: EnvBase) -> None:
    """Turns off what a family does for training only (Atari's episodic life and reward clipping), through a
    `use_evaluation_protocol()` method of its env: evaluations, records and replays see the env's own episodes."""
    hook = getattr(innermost_env(env), "use_evaluation_protocol", None)
    if callable(hook):
        hook()


def normalization(env: EnvBase):
    """The Normalization transform of `env` (env.normalize_obs / normalize_reward), or None."""
    from unified.envs.normalization import Normalization

    return next((t for t in _levels(env)[0] if isinstance(t, Normalization)), None)


def is_pixel_env(env: EnvBase) -> bool:
    return len(env.observation_spec["observation"].shape) - len(env.batch_size) == 3


def observation_keys(env: EnvBase) -> tuple[str, ...]:
    """The keys the policy reads, in the order its network concatenates them: ("observation",) for most envs; a
    dict-observation env (unified.envs.robotics) names its own in a `policy_keys` attribute. The one list
    networks, replay buffers, datasets, exports and hindsight relabelling read."""
    keys = getattr(innermost_env(env), "policy_keys", None)
    return tuple(keys) if keys else ("observation",)


def stored_observation_keys(env: EnvBase) -> tuple[str, ...]:
    """Every observation entry an env gives as data, policy input or not, the policy's first: what datasets record
    (a goal env's achieved_goal too, which hindsight relabelling reads); `stored_keys` of a dict-observation env."""
    keys = getattr(innermost_env(env), "stored_keys", None)
    return tuple(keys) if keys else observation_keys(env)


def observation_shape(env: EnvBase):
    """One env's observation shape (the batch dims left out): a tuple, or for a dict-observation env a dict
    {key: shape} of its `observation_keys` (unified.networks.base.is_dict_shape tells them apart)."""
    keys, batch = observation_keys(env), len(env.batch_size)
    if keys == ("observation",):
        return tuple(env.observation_spec["observation"].shape[batch:])
    return {key: tuple(env.observation_spec[key].shape[batch:]) for key in keys}


def observation_shapes(env: EnvBase) -> dict[str, tuple[int, ...]]:
    """{key: one env's shape} of every key the env observes that a policy reads (`observation_keys`)."""
    batch = len(env.batch_size)
    return {key: tuple(env.observation_spec[key].shape[batch:]) for key in observation_keys(env)}


def goal_reward(env: EnvBase):
    """A goal env's batched `compute_reward(achieved_goal, desired_goal, info) -> reward` (the task's own, on
    tensors: unified.envs.robotics), found under any transforms; None for an env without goals."""
    reward = getattr(innermost_env(env), "compute_reward", None)
    return reward if callable(reward) else None


def with_policy_transforms(env: EnvBase, policy) -> EnvBase:
    """A recurrent policy needs its hidden-state primer and an InitTracker on the env."""
    from torchrl.envs import Compose, InitTracker
    from torchrl.modules import get_primers_from_module

    primers = get_primers_from_module(policy, warn=False, strict=False)
    if primers is None:
        return env
    return TransformedEnv(env, Compose(InitTracker(), primers))


def innermost_env(env: EnvBase) -> EnvBase:
    """The env inside every TransformedEnv level of `env`."""
    return _levels(env)[1]


# ------------------------------------------------------------------ replays: what a family shows
# A replay (unified.replay) draws copy 0 of an env and names its observation entries and actions.
# Each family says what to draw as plain data, one of the scene specs below: a `replay_scene()`
# method on its EnvBase, or a handler registered here for a class it does not own (TorchRL's
# GymWrapper, in unified/envs/gym.py); an env with neither but a `render(env_index)` method is drawn
# as that image. Class attributes `observation_names` / `action_names` name the entries (others are
# numbered). unified.episodes.scenes turns a spec into a Rerun drawing; nothing here imports unified.replay.


@dataclass(frozen=True)
class ImageSceneSpec:
    """Copy 0 draws itself: `render()` returns its picture now, HxWx3 uint8."""

    render: Callable[[], np.ndarray]


@dataclass(frozen=True)
class CartPoleSceneSpec:
    """A cart and pole: `state()` is copy 0's (x, theta) now; the pole is 2 * half_length long."""

    state: Callable[[], tuple[float, float]]
    half_length: float
    x_threshold: float
    survives_done: bool = True  # False: the env resets itself when an episode ends (gymnasium autoreset)


@dataclass(frozen=True)
class MujocoSceneSpec:
    """A MuJoCo model; `sync(data)` copies copy 0's positions into a scratch MjData of it."""

    model: Any  # mujoco.MjModel
    sync: Callable[[Any], None]
    survives_done: bool = True


SceneSpec = Union[ImageSceneSpec, CartPoleSceneSpec, MujocoSceneSpec]
SceneHandler = Callable[[EnvBase], Optional[SceneSpec]]
SCENE_HANDLERS: dict[type, SceneHandler] = {}


def register_scene_handler(cls: type, handler: SceneHandler) -> None:
    SCENE_HANDLERS[cls] = handler


def scene_spec(env: EnvBase) -> Optional[SceneSpec]:
    """What a replay draws of copy 0 of `env`, or None for an env it cannot draw."""
    base = innermost_env(env)
    hook = getattr(base, "replay_scene", None)
    if callable(hook):
        return hook()
    for cls, handler in SCENE_HANDLERS.items():
        if isinstance(base, cls):
            return handler(base)
    render = getattr(base, "render", None)
    if callable(render):
        return ImageSceneSpec(lambda: render(0))
    return None


def replay_names(env: EnvBase) -> tuple[Optional[list[str]], Optional[list[str]]]:
    """(observation entry names, action names) of `env`'s family, each None where it names none."""
    base = innermost_env(env)
    observations, actions = getattr(base, "observation_names", None), getattr(base, "action_names", None)
    return (None if observations is None else list(observations)), (None if actions is None else list(actions))


def copy_mujoco_positions(src) -> Callable[[Any], None]:
    """A MujocoSceneSpec's `sync` for an env copy's own MjData `src`: its qpos and mocap poses."""

    def sync(data) -> None:
        data.qpos[:] = src.qpos
        if data.mocap_pos.size:
            data.mocap_pos[:] = src.mocap_pos
            data.mocap_quat[:] = src.mocap_quat

    return sync


# ------------------------------------------------------------------ exact resume: the env's own state
# A run resumed from a checkpoint collects what the uninterrupted run would have only if the env's
# simulator, random generators and transform buffers come back as they were. `env_state` gathers
# them as plain data (tensors, numbers, strings, None, lists and dicts), which
# `torch.load(weights_only=True)` reads back; `load_env_state` puts them into an env built from the
# same config (any seed). Each env family owns its part: a `sim_state()` / `load_sim_state(state)`
# pair on its EnvBase, or a handler registered here for a class it does not own (TorchRL's
# GymWrapper, in unified/envs/gym.py).

STATE_FORMAT = 1

StateSaver = Callable[[EnvBase], dict]
StateLoader = Callable[[EnvBase, dict], None]
STATE_HANDLERS: dict[type, tuple[StateSaver, StateLoader]] = {}


class InexactState(Exception):
    """A simulator whose state cannot be saved exactly; the message says what and why."""


def register_state_handler(cls: type, save: StateSaver, load: StateLoader) -> None:
    STATE_HANDLERS[cls] = (save, load)


def _state_methods(env: EnvBase) -> tuple[StateSaver, StateLoader]:
    if callable(getattr(env, "sim_state", None)):
        return type(env).sim_state, type(env).load_sim_state
    for cls, methods in STATE_HANDLERS.items():
        if isinstance(env, cls):
            return methods
    raise InexactState("this env type has no sim_state()")


def _levels(env: EnvBase) -> tuple[list, EnvBase]:
    """The transforms of every TransformedEnv level, outermost first, and the env inside them all."""
    transforms = []
    while isinstance(env, TransformedEnv):
        transforms.append(env.transform)
        env = env.base_env
    return transforms, env


def env_state(env: EnvBase) -> dict:
    """Everything `env` needs to step on exactly as it would have; see `load_env_state`.

    An env whose simulator cannot be saved gives {"exact": False, "reason": ...} instead
    (`env_state_exact` reads it), and loading that does nothing.
    """
    transforms, base = _levels(env)
    try:
        save, _ = _state_methods(base)
        sim = save(base)
    except InexactState as err:
        return {"format": STATE_FORMAT, "exact": False, "reason": f"{type(base).__name__}: {err}"}
    return {
        "format": STATE_FORMAT,
        "exact": True,
        "reason": "",
        "env": type(base).__name__,
        "transforms": [_transform_state(t) for t in transforms],
        "sim": sim,
    }


def load_env_state(env: EnvBase, state: dict) -> None:
    """Puts `env_state(a)` into `env`, built from a's config (its seed may differ): stepping both
    with the same actions (and the same carrier tensordict) then gives identical outputs."""
    if not state.get("exact", False):
        return  # nothing exact to restore: the caller tells the user (env_state_exact)
    if state.get("format") != STATE_FORMAT:
        raise ValueError(f"env state format {state.get('format')!r}; this version reads {STATE_FORMAT}")
    transforms, base = _levels(env)
    if type(base).__name__ != state["env"] or len(transforms) != len(state["transforms"]):
        raise ValueError(
            f"env state of a {state['env']} under {len(state['transforms'])} transform level(s); "
            f"this env is a {type(base).__name__} under {len(transforms)}"
        )
    for transform, saved in zip(transforms, state["transforms"]):
        _load_transform_state(transform, saved, base.device)
    _, load = _state_methods(base)
    load(base, state["sim"])


def env_state_exact(state: dict) -> tuple[bool, str]:
    """(True, "") when `state` restores its env exactly, else (False, why not)."""
    return bool(state.get("exact", False)), str(state.get("reason", ""))


# --- transforms: module buffers (CatFrames' frame stacks) and VecGymEnvTransform's autoreset memo
def _transform_state(transform: torch.nn.Module) -> dict:
    from torchrl.envs import VecGymEnvTransform

    out = {}
    for name, module in transform.named_modules():
        buffers = {
            key: None if isinstance(buf, UninitializedBuffer) else buf.detach().cpu().clone()
            for key, buf in module._buffers.items()
            if buf is not None
        }
        entry = {"type": type(module).__name__, "buffers": buffers}
        if isinstance(module, VecGymEnvTransform):
            # the reset observations of the envs that ended last step, swapped back in by the next reset
            entry["memo"] = {key: _tensordict_state(value) for key, value in module._memo.items()}
        out[name] = entry
    return out


def _load_transform_state(transform: torch.nn.Module, state: dict, device) -> None:
    from torchrl.envs import VecGymEnvTransform

    modules = dict(transform.named_modules())
    if [(n, type(m).__name__) for n, m in modules.items()] != [(n, s["type"]) for n, s in state.items()]:
        raise ValueError(
            f"env state of transforms {[s['type'] for s in state.values()]}; this env has "
            f"{[type(m).__name__ for m in modules.values()]}"
        )
    for name, module in modules.items():
        for key, saved in state[name]["buffers"].items():
            current = module._buffers.get(key)
            if saved is None:  # not filled yet: made again lazily on the first call, as it was
                setattr(module, key, UninitializedBuffer(device=torch.device("cpu"), dtype=torch.get_default_dtype()))
            else:
                to = device if current is None or isinstance(current, UninitializedBuffer) else current.device
                setattr(module, key, saved.to(to).clone())
        if isinstance(module, VecGymEnvTransform):
            module._memo = {key: _tensordict_from_state(value, device) for key, value in state[name]["memo"].items()}


def _tensordict_state(value):
    from tensordict import TensorDictBase

    if isinstance(value, TensorDictBase):
        return {"tensordict": tensordict_items(value), "batch_size": list(value.batch_size)}
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().clone()
    return value


def _tensordict_from_state(value, device):
    if isinstance(value, dict) and "tensordict" in value:
        return tensordict_from_items(value["tensordict"], value["batch_size"], device).clone()
    if isinstance(value, torch.Tensor):
        return value.to(device).clone()
    return value


# --- shared by the families: named tensors, generators, plain Python/numpy attributes, MuJoCo
def tensors_state(obj, names) -> dict:
    return {name: getattr(obj, name).detach().cpu().clone() for name in names}


def load_tensors_state(obj, state: dict, names) -> None:
    for name in names:
        getattr(obj, name).copy_(state[name])  # in place: views of these tensors (numpy, slices) stay valid


BIT_GENERATORS = {
    cls.__name__: cls
    for cls in (np.random.PCG64, np.random.PCG64DXSM, np.random.MT19937, np.random.Philox, np.random.SFC64)
}


class _Unsaved(Exception):
    """A value that is no plain data (an object): `encode` leaves it out."""


def encode(value):
    """A Python/numpy value as plain data that torch.load(weights_only=True) reads back, tagged
    where `decode` must rebuild a numpy type; objects raise _Unsaved."""
    if isinstance(value, np.generic):  # first: np.float64 is also a float, but pickles as a numpy object
        if value.dtype.kind not in "biufc":
            raise _Unsaved
        return {"npscalar": torch.from_numpy(np.asarray(value).copy())}
    if value is None or isinstance(value, (bool, int, float, str)):
        return value  # 128-bit ints (PCG64 states) round-trip through weights_only as they are
    if isinstance(value, torch.Tensor):
        return value.detach().cpu().clone()
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject or value.dtype.kind not in "biufc":
            raise _Unsaved
        return {"ndarray": torch.from_numpy(np.ascontiguousarray(value).copy())}
    if isinstance(value, np.random.Generator):
        return {"generator": encode(value.bit_generator.state)}
    if isinstance(value, np.random.RandomState):
        return {"random_state": encode(value.get_state(legacy=False))}
    if isinstance(value, dict) and all(isinstance(k, str) for k in value):
        return {"dict": {k: encode(v) for k, v in value.items()}}
    if isinstance(value, (list, tuple)):
        return {"tuple" if isinstance(value, tuple) else "list": [encode(v) for v in value]}
    raise _Unsaved


def decode(saved, current=None):
    """The value `encode` saved; arrays and generators are written into `current` where it fits
    (other references to them, such as views into a simulator, stay valid)."""
    if not isinstance(saved, dict):
        return saved
    ((tag, value),) = saved.items()
    if tag == "ndarray":
        array = value.numpy()
        fits = isinstance(current, np.ndarray) and (current.shape, current.dtype) == (array.shape, array.dtype)
        if fits and current.flags.writeable:
            current[...] = array
            return current
        return array.copy()
    if tag == "npscalar":
        return value.numpy()[()]
    if tag == "generator":
        state = decode(value)
        if not (
            isinstance(current, np.random.Generator) and type(current.bit_generator).__name__ == state["bit_generator"]
        ):
            current = np.random.Generator(
                BIT_GENERATORS[state["bit_generator"]]()
            )  # a name from the file picks no other class
        current.bit_generator.state = state
        return current
    if tag == "random_state":
        current = current if isinstance(current, np.random.RandomState) else np.random.RandomState()
        current.set_state(decode(value))
        return current
    if tag == "dict":
        return {k: decode(v, current.get(k) if isinstance(current, dict) else None) for k, v in value.items()}
    items = [decode(v) for v in value]
    return tuple(items) if tag == "tuple" else items


def numpy_rng_state(generator: np.random.Generator) -> dict:
    return encode(generator)


def load_numpy_rng_state(generator: np.random.Generator, state: dict) -> np.random.Generator:
    return decode(state, generator)


def object_state(obj, skip=()) -> tuple[dict, dict]:
    """(the plain-data attributes of `obj` encoded, its other attributes by name).

    Lists and dicts that hold objects are taken for configuration and left out of both; the
    caller judges the objects it gets back (a simulator handle, or something stateless)."""
    state, objects = {}, {}
    for name, value in vars(obj).items():
        if name in skip:
            continue
        try:
            state[name] = encode(value)
        except _Unsaved:
            if not isinstance(value, (dict, list, tuple)):
                objects[name] = value
    return state, objects


def load_object_state(obj, state: dict) -> None:
    for name, saved in state.items():
        setattr(obj, name, decode(saved, getattr(obj, name, None)))


def is_stateless(value) -> bool:
    """Functions, classes, modules, enums and locks: attributes that hold no simulation state."""
    return isinstance(
        value,
        (
            types.FunctionType,
            types.BuiltinFunctionType,
            types.MethodType,
            functools.partial,
            type,
            types.ModuleType,
            enum.Enum,
            type(threading.Lock()),
        ),
    )


# MjModel arrays a task may change while it runs (targets moved at reset, terrain redrawn, colours):
# the model's element properties; meshes, textures and compiled sparsity never change
MUJOCO_MODEL_PREFIXES = (
    "body_",
    "geom_",
    "site_",
    "cam_",
    "light_",
    "mat_",
    "jnt_",
    "dof_",
    "actuator_",
    "tendon_",
    "eq_",
    "sensor_",
    "hfield_data",
    "qpos0",
    "qpos_spring",
)
# MjData arrays left out: those of the current contacts, constraints and their islands (iacc, ifrc:
# per island dof; mj_forward remakes them on loading, sized to match), and plugin_data (pointers)
MUJOCO_DATA_UNSAVED = (
    "efc_",
    "iefc_",
    "efm_",
    "island_",
    "map_",
    "dof_island",
    "tree_island",
    "iacc",
    "ifrc",
    "plugin_data",
)


def mujoco_state(model, data) -> dict:
    """One MuJoCo simulation: mjSTATE_INTEGRATION (all mj_step reads: time, qpos, qvel, act, the
    solver's warmstart, controls, applied forces, mocap, equality flags, userdata, plugin and history
    state), the model arrays a task may have changed, and the data's computed arrays (positions,
    velocities, forces of the last substep: envs read some before stepping, e.g. Ant's xpos)."""
    import mujoco

    if model.opt.enableflags & mujoco.mjtEnableBit.mjENBL_SLEEP:
        raise InexactState("MuJoCo sleeping is enabled and which bodies sleep is no part of mjSTATE_INTEGRATION")
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    options = {
        name: encode(getattr(model.opt, name))
        for name in dir(model.opt)
        if not name.startswith("_") and isinstance(getattr(model.opt, name), (int, float, np.ndarray))
    }
    return {
        "spec": int(spec),
        "state": torch.from_numpy(state),
        "opt": options,
        "model": _numeric_arrays(model, lambda name: name.startswith(MUJOCO_MODEL_PREFIXES)),
        "data": _numeric_arrays(data, lambda name: not name.startswith(("_", *MUJOCO_DATA_UNSAVED))),
    }


def load_mujoco_state(model, data, state: dict) -> None:
    import mujoco

    for name, array in state["model"].items():
        getattr(model, name)[...] = array.numpy()
    for name, value in state["opt"].items():
        current = getattr(model.opt, name)
        if isinstance(current, np.ndarray):
            current[...] = decode(value)
        else:
            setattr(model.opt, name, decode(value))
    saved = state["state"].numpy()
    mujoco.mj_setState(model, data, saved, state["spec"])
    mujoco.mj_forward(model, data)  # contacts and constraints of the restored state, in this data's own arena
    for name, array in state["data"].items():  # then the saved ones, computed from the substep before
        current = getattr(data, name)
        if current.shape == tuple(array.shape):
            current[...] = array.numpy()
    mujoco.mj_setState(model, data, saved, state["spec"])  # last: mj_forward overwrote the solver's warmstart


def _numeric_arrays(obj, keep: Callable[[str], bool]) -> dict[str, torch.Tensor]:
    """Copies of the non-empty numeric array attributes of a MuJoCo struct whose names `keep` takes."""
    arrays = {}
    for name in dir(obj):
        if keep(name):
            value = getattr(obj, name)
            if isinstance(value, np.ndarray) and value.size and value.dtype.kind in "biuf":
                arrays[name] = torch.from_numpy(value.copy())
    return arrays
