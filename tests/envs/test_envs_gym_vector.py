"""The gym adapter's lean vector env (unified.envs.gym.VectorGymEnv) against TorchRL's GymWrapper."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs import GymWrapper
from torchrl.envs.utils import check_env_specs

from unified.config.schemas import compose_config
from unified.envs import gym as gym_env
from unified.envs import make_env
from unified.envs.base import innermost_env

CPU = torch.device("cpu")
KEYS = [
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "truncated"),
]


def build(overrides, num_envs: int, lean: bool, monkeypatch):
    with monkeypatch.context() as patch:
        if not lean:
            patch.setattr(gym_env, "lean_vector_env", lambda vec: False)
        return make_env(compose_config(overrides).env, num_envs, CPU, seed=3)


def rollout(env, steps: int):
    torch.manual_seed(0)
    return env.rollout(steps, break_when_any_done=False).select(*KEYS)


def test_lean_env_steps_as_gymwrapper_does(monkeypatch):
    """CartPole, three copies whose episodes end at different steps: the same data, step for step."""
    lean, stock = build(["env=gym"], 3, True, monkeypatch), build(["env=gym"], 3, False, monkeypatch)
    assert isinstance(innermost_env(lean), gym_env.VectorGymEnv) and isinstance(innermost_env(stock), GymWrapper)
    assert lean.observation_spec["observation"] == stock.observation_spec["observation"]
    assert lean.action_spec == stock.action_spec
    ours, theirs = rollout(lean, 300), rollout(stock, 300)
    ends = ours["next", "done"].squeeze(-1)
    assert ends.sum() >= 6 and not (ends.all(0) | ~ends.any(0)).all(), "episodes must end, at different steps per copy"
    for key in KEYS:
        assert torch.equal(ours[key], theirs[key]), key


def test_new_episode_starts_where_its_simulator_is(monkeypatch):
    """HalfCheetah with all copies ending together (where GymWrapper resets every copy once more): the
    first observation of each new episode is the state the simulator is in."""
    env = build(["env=halfcheetah", "env.max_steps=3"], 2, True, monkeypatch)
    vec = innermost_env(env)._env
    td = env.reset()
    for step in range(7):
        td["action"] = env.action_spec.rand()
        out, td = env.step_and_maybe_reset(td)
        assert out["next", "done"].all() == (step % 3 == 2)
        observed = td["observation"].numpy()
        for i, sub in enumerate(vec.envs):
            np.testing.assert_allclose(observed[i], sub.unwrapped._get_obs(), rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("overrides", [["env=gym"], ["env=halfcheetah"]])
def test_lean_env_output_dtypes(overrides, monkeypatch):
    env = build(overrides, 2, True, monkeypatch)
    td = env.rand_step(env.reset())
    assert td["observation"].dtype == torch.float32 and td["next", "reward"].shape == (2, 1)
    assert td["next", "done"].dtype == torch.bool
    check_env_specs(env)  # TorchRL's own check: every key, shape and dtype the specs declare
