"""Exact resume of the envs themselves (unified.envs.base.env_state): env A steps into some episodes,
its state goes through torch.save / torch.load(weights_only=True) into env B of another seed, and
both then step on with the same actions, through episode ends and TorchRL's autoreset
(step_and_maybe_reset, as the Collector steps), giving bit-identical outputs."""

from __future__ import annotations

import io

import pytest
import torch
from tensordict import TensorDictBase
from torchrl.data import Unbounded
from torchrl.envs import Compose, InitTracker, TensorDictPrimer, TransformedEnv

from unified.envs import make_env
from unified.envs.base import decode, encode, env_state, env_state_exact, innermost_env, load_env_state

from conftest import compose_config

CPU = torch.device("cpu")
PIXELS = "needs headless EGL rendering"

# option -> (overrides, steps before the save, steps compared after it); small step limits so that
# episodes end (and autoreset) in both stretches
CASES = {
    "cartpole": (["env=cartpole", "env.max_steps=12"], 30, 40),
    "cartpole_seed": (["env=cartpole_seed", "env.max_steps=12"], 30, 40),
    "cartpole_stack2": (["env=cartpole", "env.max_steps=12", "env.frame_stack=2"], 30, 40),
    "catch": (
        ["env=catch", "env.size=24", "env.ball_size=2", "env.bar_height=6", "env.end_score=2", "env.max_steps=20"],
        30,
        40,
    ),
    "catch_stack2": (
        ["env=catch", "env.size=24", "env.ball_size=2", "env.bar_height=6", "env.max_steps=9", "env.frame_stack=2"],
        20,
        30,
    ),
    "ballbalance": (["env=ballbalance", "env.max_steps=8"], 20, 25),
    "driving": (["env=driving", "env.max_steps=10"], 25, 30),
    "gym": (["env=gym", "env.max_steps=12"], 30, 40),
    "gym_pendulum": (["env=gym", "env.id=Pendulum-v1", "env.max_steps=6"], 15, 20),
    "gym_stack2": (["env=gym", "env.max_steps=12", "env.frame_stack=2"], 30, 40),
    "halfcheetah": (["env=halfcheetah", "env.max_steps=6"], 15, 20),
    "gym_ant": (
        ["env=gym", "env.id=Ant-v5", "env.max_steps=6"],
        15,
        20,
    ),  # its step reads xpos, computed before the save
    "halfcheetah_pixels_stack2": (
        ["env=halfcheetah", "env.max_steps=5", "env.pixels=true", "env.image_size=24", "env.frame_stack=2"],
        12,
        14,
    ),
    "pendulum": (["env=pendulum", "env.max_steps=6"], 15, 20),
    "dmc": (["env=dmc", "env.max_steps=6"], 15, 20),
    "dmc_reacher": (
        ["env=dmc", "env.domain=reacher", "env.task=easy", "env.max_steps=6"],
        15,
        20,
    ),  # its reset moves a model geom
    "dmc_pixels_stack2": (
        [
            "env=dmc",
            "env.domain=cartpole",
            "env.task=swingup",
            "env.max_steps=5",
            "env.pixels=true",
            "env.image_size=24",
            "env.frame_stack=2",
        ],
        12,
        14,
    ),
    "robotics": (["env=robotics", "env.max_steps=6"], 15, 20),
}


def egl_available() -> bool:
    try:
        from mujoco.egl import GLContext

        GLContext(8, 8).free()
        return True
    except Exception:  # no EGL library or device
        return False


def build(overrides, seed: int, num_envs: int = 2):
    if any(o.endswith("pixels=true") for o in overrides) and not egl_available():
        pytest.skip(PIXELS)
    if "env=robotics" in overrides:
        pytest.importorskip("gymnasium_robotics", reason="gymnasium-robotics (PointMaze) is not installed")
    return make_env(compose_config(overrides).env, num_envs, CPU, seed=seed)


def roundtrip(state: dict) -> dict:
    """What a checkpoint gives back: torch.save, then torch.load with weights_only (no pickled objects)."""
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


def rollout(env, carrier: TensorDictBase, actions, probe=None) -> tuple[list, TensorDictBase]:
    """Steps as the Collector does; each step's output, with `probe(env)` after it where given."""
    outputs = []
    for action in actions:
        carrier.set("action", action.clone())
        out, carrier = env.step_and_maybe_reset(carrier)
        outputs.append(out.clone() if probe is None else (out.clone(), probe(env)))
    return outputs, carrier


def same(a, b) -> bool:
    """Equal to the bit (NaN equal to NaN), for tensors, tensordicts and nested plain data."""
    if isinstance(a, TensorDictBase):
        keys = sorted(a.keys(True, True), key=str)
        return keys == sorted(b.keys(True, True), key=str) and all(same(a[k], b[k]) for k in keys)
    if isinstance(a, torch.Tensor):
        if not isinstance(b, torch.Tensor) or a.shape != b.shape or a.dtype != b.dtype:
            return False
        if a.is_floating_point():
            return bool(((a == b) | (a.isnan() & b.isnan())).all())
        return torch.equal(a, b)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b or (a != a and b != b)


def ends(outputs) -> int:
    return int(sum((out[0] if isinstance(out, tuple) else out)["next", "done"].sum() for out in outputs))


def check_resume(make, warmup: int, compare: int, actions=None, ends_before: bool = True, probe=None) -> None:
    """A steps `warmup` steps, is saved and loaded into B (another seed, stepped elsewhere before),
    then A and B step `compare` more with the same actions: every output (and `probe(env)`) is identical."""
    a, b = make(1), make(2)
    try:
        torch.manual_seed(0)
        actions = actions or [a.action_spec.rand() for _ in range(warmup + compare)]
        before, carrier = rollout(a, a.reset(), actions[:warmup])
        assert ends(before) > 0 or not ends_before, "no episode ended before the save: lower env.max_steps"
        state = roundtrip(env_state(a))
        assert env_state_exact(state) == (True, "")

        rollout(b, b.reset(), actions[:3])  # B's own state differs from A's
        assert not same(env_state(b)["sim"], state["sim"])
        load_env_state(b, state)
        assert same(roundtrip(env_state(b)), state)  # loading put back everything saving reads

        out_a, _ = rollout(a, carrier.clone(), actions[warmup:], probe)
        out_b, _ = rollout(b, carrier.clone(), actions[warmup:], probe)
        assert ends(out_a) > 0, "no episode ended after the save: lower env.max_steps"
        for step, (x, y) in enumerate(zip(out_a, out_b)):
            assert same(x, y), f"step {step} after the resume differs"
    finally:
        a.close(raise_if_closed=False)
        b.close(raise_if_closed=False)


@pytest.mark.parametrize("case", list(CASES))
def test_resume_is_exact(case):
    overrides, warmup, compare = CASES[case]
    check_resume(lambda seed: build(overrides, seed), warmup, compare)


def test_nested_transformed_envs():
    """The experiment's LSTM wrapping (InitTracker + TensorDictPrimer) kept as its own level over CatFrames."""
    overrides, warmup, compare = CASES["catch_stack2"]

    def make(seed):
        env = build(overrides, seed)
        primer = TensorDictPrimer(hidden=Unbounded(shape=(4,)), expand_specs=True)
        return TransformedEnv(env, Compose(InitTracker(), primer), auto_unwrap=False)

    env = make(0)
    assert isinstance(env.base_env, TransformedEnv)  # two levels: the test covers unwrapping
    assert len(env_state(env)["transforms"]) == 2
    env.close()
    check_resume(make, warmup, compare)


def test_driving_resumes_mid_contact():
    """Saved while a car is touching a wall: pymunk's cached contacts (the solver's warm start) matter.

    From this save, a Space rebuilt with only the car's pose and velocity steps car 1 differently
    (its cached contact impulses are lost), in the float64 state below what the float32 outputs
    show; replaying the episode's commands does not.
    """
    overrides = ["env=driving", "env.crash_impulse=1e9", "env.max_steps=60"]  # contacts do not end episodes
    generator = torch.Generator().manual_seed(1)
    actions = [
        torch.multinomial(torch.tensor([0.5, 0.2, 0.2, 0.1]), 2, replacement=True, generator=generator)
        for _ in range(97)
    ]

    a = build(overrides, 1)
    rollout(a, a.reset(), actions[:57])
    assert a.spaces[1]._get_arbiters(), "car 1 touches nothing at the save"
    a.close()
    cars = lambda env: [[*car.position, car.angle, *car.velocity, car.angular_velocity] for car in env.bodies]  # noqa: E731  (float64)
    check_resume(lambda seed: build(overrides, seed), 57, 40, actions=actions, ends_before=False, probe=cars)


def test_plain_data_roundtrip():
    """numpy values come back with their types (np.float64 is a float that would pickle as numpy)."""
    import numpy as np

    generator, legacy = np.random.default_rng(7), np.random.RandomState(7)
    value = {
        "f": np.float64(0.1),
        "i": np.int32(-3),
        "b": np.bool_(True),
        "array": np.arange(6, dtype=np.uint8).reshape(2, 3),
        "big": 2**127 + 1,
        "items": (1, [2.5, None, "x"]),
        "rng": generator,
        "legacy": legacy,
    }
    back = decode(roundtrip(encode(value)))
    assert (
        type(back["f"]) is np.float64
        and back["f"] == 0.1
        and type(back["i"]) is np.int32
        and type(back["b"]) is np.bool_
    )
    assert back["array"].dtype == np.uint8 and (back["array"] == value["array"]).all()
    assert back["big"] == 2**127 + 1 and back["items"] == (1, [2.5, None, "x"])
    assert back["rng"].random() == generator.random() and back["legacy"].random_sample() == legacy.random_sample()


def test_unsaveable_simulator_is_reported():
    """An attribute of unknown type in a gymnasium env: env_state says it is not exact, and why."""
    env = build(["env=gym"], 0)
    innermost_env(env)._env.envs[0].unwrapped.world = object()  # as a Box2D env keeps its b2World
    state = roundtrip(env_state(env))
    exact, reason = env_state_exact(state)
    assert not exact and "world" in reason and "object" in reason
    other = build(["env=gym"], 1)
    before = env_state(other)
    load_env_state(other, state)  # does nothing
    assert same(env_state(other), before)
