"""BallBalance (unified/envs/ballbalance.py): specs, seeding, the reward protocol (+0.1 a step, -1
and termination on a fall, 100 at most), body poses, rendering, and that PPO learns it."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from unified.envs import make_env
from unified.envs.ballbalance import BALL_RADIUS, PLATFORM_HALF, STATE_SPEC, BallBalanceConfig, BallBalanceEnv
from unified.loop.experiment import EVAL_SEED_OFFSET

from conftest import compose_config, run_config

CENTRED = dict(init_tilt=0.0, init_offset=0.0, init_speed=0.0)  # level platform, ball at rest in the middle


def rollout(env: BallBalanceEnv, actions: torch.Tensor):
    """Steps `env` through the fixed actions [T, N, 2], resetting finished envs (as a collector does)."""
    steps = iter(actions)
    return env.rollout(len(actions), policy=lambda td: td.set("action", next(steps)), break_when_any_done=False)


def fixed_actions(steps: int, num_envs: int) -> torch.Tensor:
    return torch.rand(steps, num_envs, 2, generator=torch.Generator().manual_seed(5)) * 2 - 1


@pytest.mark.parametrize("num_envs", [1, 4])
def test_specs(num_envs):
    env = BallBalanceEnv(num_envs)
    check_env_specs(env, seed=0)
    assert env.observation_spec["observation"].shape == (num_envs, 8)
    assert env.action_spec.shape == (num_envs, 2)
    assert env.action_spec.space.low.min() == -1 and env.action_spec.space.high.max() == 1


def test_same_seed_same_trajectory_and_different_seeds_differ():
    actions = fixed_actions(60, 3)

    def observations(seed):
        env = BallBalanceEnv(3)
        env.set_seed(seed)
        return rollout(env, actions)["next", "observation"]

    first, again, other = observations(7), observations(7), observations(8)
    assert torch.equal(first, again)
    assert not torch.allclose(first, other)


def test_each_env_depends_on_its_own_seed_stream_only():
    """Env 0 of a batch of 3 is the single env with the same seed, resets included."""
    actions = fixed_actions(80, 3)
    single, batch = BallBalanceEnv(1), BallBalanceEnv(3)
    single.set_seed(3)
    batch.set_seed(3)
    one, three = rollout(single, actions[:, :1]), rollout(batch, actions)
    assert one["next", "done"].any()  # the comparison spans a reset
    assert torch.equal(one["next", "observation"][0], three["next", "observation"][0])


def test_balanced_ball_earns_the_100_point_maximum():
    """Level platform, ball at rest in the middle, no actions: +0.1 for each of the 1000 steps."""
    env = BallBalanceEnv(2, BallBalanceConfig(**CENTRED))
    env.set_seed(0)
    out = rollout(env, torch.zeros(1000, 2, 2))
    reward = out["next", "reward"].squeeze(-1)
    assert torch.allclose(reward, torch.full_like(reward, 0.1))
    assert reward.sum(-1).tolist() == pytest.approx([100.0, 100.0], abs=1e-3)
    assert not out["next", "terminated"].any()
    truncated = out["next", "truncated"].squeeze(-1)
    assert truncated[:, -1].all() and not truncated[:, :-1].any()  # the 1000th step, and only it


def test_full_tilt_drops_the_ball_with_minus_one_and_terminates():
    env = BallBalanceEnv(1, BallBalanceConfig(**CENTRED))
    env.set_seed(0)
    out = env.rollout(200, policy=lambda td: td.set("action", torch.tensor([[1.0, 0.0]])), break_when_any_done=True)
    reward = out["next", "reward"].squeeze()
    steps = len(reward)
    assert 3 < steps < 200  # rolls off within a few seconds, not at once
    assert reward[-1].item() == pytest.approx(-1.0)
    assert torch.allclose(reward[:-1], torch.full_like(reward[:-1], 0.1))
    assert out["next", "terminated"][0, -1].item() and not out["next", "truncated"][0, -1].item()
    assert not out["next", "done"][0, :-1].any()
    # it fell off the downhill edge: tilting about x lowers the -y side
    relative = out["next", "observation"][0, -1, 2:5]
    assert relative[1] < -(PLATFORM_HALF[1] - BALL_RADIUS)


def test_max_steps_truncates_and_partial_reset_leaves_the_others():
    env = BallBalanceEnv(2, BallBalanceConfig(max_steps=5, **CENTRED))
    env.set_seed(0)
    out = rollout(env, torch.zeros(12, 2, 2))
    truncated = out["next", "truncated"].squeeze(-1)
    assert truncated[:, 4].all() and truncated[:, 9].all() and truncated.sum() == 4
    assert out["next", "reward"].sum().item() == pytest.approx(0.1 * 24)

    env = BallBalanceEnv(2)
    env.set_seed(1)
    env.reset()
    env.rand_step()
    before = env.state.copy()
    env.reset(TensorDict({"_reset": torch.tensor([[False], [True]])}, batch_size=[2]))
    assert np.array_equal(env.state[0], before[0]) and not np.array_equal(env.state[1], before[1])
    assert env.steps.tolist() == [1, 0]


def test_initial_ball_rests_on_the_platform_within_the_configured_ranges():
    cfg = BallBalanceConfig()
    env = BallBalanceEnv(64, cfg)
    env.set_seed(2)
    obs = env.reset()["observation"]
    assert obs[:, :2].abs().max() <= cfg.init_tilt
    assert obs[:, 2:4].abs().max() <= cfg.init_offset + 0.5  # the tilt moves the offset a little
    assert not torch.from_numpy(env._fallen()).any()


def test_body_poses_match_mujoco_kinematics():
    env = BallBalanceEnv(3)
    env.set_seed(1)
    env.reset()
    for _ in range(3):
        env.rand_step()
    poses = env.body_poses()
    data = mujoco.MjData(env.model)
    for i in range(3):
        mujoco.mj_setState(env.model, data, env.state[i], STATE_SPEC)
        mujoco.mj_kinematics(env.model, data)
        for body in ("platform", "ball"):
            index = env.model.body(body).id
            np.testing.assert_allclose(poses[body]["position"][i], data.xpos[index], atol=1e-9)
            np.testing.assert_allclose(poses[body]["quaternion"][i], data.xquat[index], atol=1e-9)


def egl_or_skip() -> None:
    try:
        from mujoco.egl import GLContext

        GLContext(8, 8).free()
    except Exception as err:  # no EGL library or device: rendering cannot be tested here
        pytest.skip(f"headless EGL rendering unavailable ({type(err).__name__}: {err})")


def test_render_returns_an_rgb_image_that_follows_the_state():
    egl_or_skip()
    env = BallBalanceEnv(2, BallBalanceConfig(render_size=96))
    env.set_seed(0)
    env.reset()
    try:
        first = env.render(0)
        assert first.shape == (96, 96, 3) and first.dtype == np.uint8 and first.std() > 5
        assert not np.array_equal(first, env.render(1))  # a different env, a different picture
    finally:
        env.close()


def test_yaml_composes_and_builds():
    cfg = compose_config(["env=ballbalance"])
    assert cfg.env.adapter == "ballbalance" and cfg.env.max_steps == 1000
    env = make_env(cfg.env, 2, torch.device("cpu"), seed=0)
    assert env.rollout(3)["next", "observation"].shape == (2, 3, 8)


def random_window_reward(cfg, seed: int, steps: int) -> float:
    """The evaluation's measure for a uniformly random policy: reward summed over `steps`."""
    env = make_env(cfg.env, cfg.env.eval_num_envs, torch.device("cpu"), seed + EVAL_SEED_OFFSET)
    torch.manual_seed(seed)
    out = env.rollout(steps, break_when_any_done=False)  # no policy: random actions from the spec
    return float(out["next", "reward"].sum() / cfg.env.eval_num_envs)


@pytest.mark.learning
def test_ppo_keeps_the_ball_up_longer_than_a_random_policy(tmp_path):
    overrides = [
        "env=ballbalance",
        "algo=ppo",
        "env.num_envs=16",
        "train.frames=20000",
        "eval.every=20000",
        "eval.steps=1000",
        "metrics.window=250",
        "checkpoint.every=100000",
        "progress=none",
        "seed=0",
    ]
    random_reward = random_window_reward(compose_config(overrides), seed=0, steps=1000)
    summary = run_config(overrides, tmp_path / "run")
    trained = summary["eval"]["last_reward"]
    # random: the ball falls every ~20 steps (about 45 per 1000 steps); balanced throughout: 100
    assert random_reward < 70
    assert trained > random_reward + 25, (trained, random_reward)
    assert summary["frames"] / max(summary["episodes"], 1) > 40  # training episodes outlast random ones (~20 steps)
