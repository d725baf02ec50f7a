"""The gymnasium form of the native envs (unified/envs/gymnasium_api.py): registration on import,
gymnasium's own env checker, seeding, config keywords and rendering."""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from torchrl.data import Bounded

import unified.envs  # noqa: F401  (registers the gymnasium ids)
from unified.common.errors import UserError
from unified.envs.gymnasium_api import GYMNASIUM_IDS, adapter_available, spec_to_space

NATIVE = {
    "unified/Catch-v0": ((1, 80, 80), 3),
    "unified/Driving-v0": ((1, 84, 84), 4),
    "unified/CartPole-v0": ((4,), 2),
}


def test_ids_are_registered_on_import():
    for env_id in ("unified/Catch-v0", "unified/Driving-v0", "unified/CartPole-v0", "unified/BallBalance-v0"):
        assert env_id in gymnasium.registry and env_id in GYMNASIUM_IDS


@pytest.mark.parametrize("env_id", list(NATIVE))
def test_gymnasium_env_checker_passes(env_id):
    env = gymnasium.make(env_id, render_mode="rgb_array")
    check_env(env.unwrapped)
    shape, actions = NATIVE[env_id]
    assert env.observation_space.shape == shape and env.action_space == gymnasium.spaces.Discrete(actions)
    obs, info = env.reset(seed=1)
    assert obs in env.observation_space and info == {}
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(reward, float) and isinstance(terminated, bool) and isinstance(truncated, bool)
    image = env.render()
    assert image.ndim == 3 and image.shape[-1] == 3 and image.dtype == np.uint8 and image.std() > 0
    env.close()


def test_seeded_resets_repeat_and_unseeded_first_resets_differ():
    def run(env, seed, steps=30):
        frames = [env.reset(seed=seed)[0]]
        for t in range(steps):
            frames.append(env.step(t % 3)[0])
        return np.stack(frames)

    a, b = gymnasium.make("unified/Catch-v0"), gymnasium.make("unified/Catch-v0")
    assert np.array_equal(run(a, 5), run(b, 5))
    assert not np.array_equal(run(a, 5), run(a, 6))
    c, d = gymnasium.make("unified/Catch-v0"), gymnasium.make("unified/Catch-v0")
    c.reset(), d.reset()
    assert not torch.equal(c.unwrapped.native.rng.get_state(), d.unwrapped.native.rng.get_state())


def test_config_fields_pass_as_make_keywords():
    env = gymnasium.make("unified/Catch-v0", size=40, bar_height=10)
    assert env.observation_space.shape == (1, 40, 40)
    with pytest.raises(UserError, match="unknown config field"):
        gymnasium.make("unified/Catch-v0", sise=40)


def test_episode_end_matches_the_native_env():
    env = gymnasium.make("unified/Driving-v0", max_steps=3)
    env.reset(seed=0)
    ends = [env.step(3)[3] for _ in range(3)]  # brake: truncated on the third step
    assert ends == [False, False, True]


def test_bounded_continuous_spec_becomes_a_box():
    space = spec_to_space(Bounded(-1.0, 1.0, shape=(2,), dtype=torch.float32))
    assert isinstance(space, gymnasium.spaces.Box) and space.shape == (2,) and space.dtype == np.float32
    assert (space.low == -1).all() and (space.high == 1).all()


def test_ballbalance_form_passes_the_checker():
    """Runs in a fresh process: MuJoCo picks its GL backend when first imported, and in this one
    torchrl imported it before MUJOCO_GL=egl (headless rendering through Mesa's EGL) could be set."""
    if not adapter_available("ballbalance"):
        pytest.skip("adapter 'ballbalance' is not registered (unified/envs/ballbalance.py not written yet)")
    code = (
        "import gymnasium, unified.envs\n"
        "from gymnasium.utils.env_checker import check_env\n"
        "env = gymnasium.make('unified/BallBalance-v0', render_mode='rgb_array')\n"
        "check_env(env.unwrapped)\n"
        "env.reset(seed=0)\n"
        "image = env.render()\n"
        "assert image.ndim == 3 and image.shape[-1] == 3 and image.dtype.name == 'uint8', image.shape\n"
        "print('CHECKED')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    assert "CHECKED" in done.stdout, done.stderr[-3000:]
