"""The gymnasium (state and pixels), dm_control and gymnasium-robotics adapters: specs at N = 1 and
N > 1, shapes, seeding, user errors, and that each yaml composes into a run."""

from __future__ import annotations

import importlib.util

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.envs.utils import check_env_specs

from unified.common.errors import UserError
from unified.envs import ENVS, make_env
from unified.envs.base import goal_reward, observation_keys, observation_shape
from unified.envs.dmc import DMCConfig
from unified.envs.gym import GymConfig, ResizeImage
from unified.envs.robotics import RoboticsConfig

from conftest import TINY, compose_config, run_config

CPU = torch.device("cpu")


def build(adapter: str, cfg, num_envs: int):
    return ENVS[adapter].target(cfg, num_envs, CPU)


def egl_or_skip() -> None:
    try:
        from mujoco.egl import GLContext

        GLContext(8, 8).free()
    except Exception as err:  # no EGL library or device: pixel envs cannot be tested here
        pytest.skip(f"headless EGL rendering unavailable ({type(err).__name__}: {err})")


def check(env, num_envs: int, obs_shape: tuple, dtype=torch.float32, steps: int = 4):
    """TorchRL's spec check, then the "observation" every step returns has the declared shape."""
    try:
        check_env_specs(env, seed=0)
        out = env.rollout(steps, break_when_any_done=False)
        assert env.observation_spec["observation"].shape == (num_envs, *obs_shape)
        assert out["next", "observation"].shape == (num_envs, steps, *obs_shape)
        assert out["next", "observation"].dtype == dtype
        return out
    finally:
        env.close(raise_if_closed=False)


def same_seed_same_trajectory(make, num_envs: int = 2, steps: int = 12):
    """Fixed actions: two envs seeded alike give one trajectory, another seed another."""
    probe = make()
    actions = torch.stack([probe.action_spec.rand() for _ in range(steps)])
    probe.close(raise_if_closed=False)

    def observations(seed):
        env = make()
        env.set_seed(seed)
        it = iter(actions)
        try:
            return env.rollout(steps, policy=lambda td: td.set("action", next(it)), break_when_any_done=False)[
                "next", "observation"
            ]
        finally:
            env.close(raise_if_closed=False)

    first, again, other = observations(3), observations(3), observations(4)
    assert torch.equal(first, again)
    assert not torch.equal(first, other)


# ---------------------------------------------------------------------------------------- gymnasium
@pytest.mark.parametrize("num_envs", [1, 3])
def test_halfcheetah_state(num_envs):
    cfg = compose_config(["env=halfcheetah"]).env
    assert cfg.id == "HalfCheetah-v5" and cfg.name == "halfcheetah"
    check(make_env(cfg, num_envs, CPU, seed=0), num_envs, (17,))  # float64 in gymnasium, float32 here


def test_halfcheetah_seeding():
    same_seed_same_trajectory(lambda: build("gym", GymConfig(id="HalfCheetah-v5"), 2))


@pytest.mark.parametrize("num_envs", [1, 3])
def test_pendulum_state(num_envs):
    cfg = compose_config(["env=pendulum"]).env
    assert cfg.id == "Pendulum-v1"
    check(make_env(cfg, num_envs, CPU, seed=0), num_envs, (3,))


@pytest.mark.parametrize("num_envs", [1, 3])
def test_gym_pixels_gray(num_envs):
    egl_or_skip()
    cfg = compose_config(["env=halfcheetah", "env.pixels=true"]).env
    out = check(make_env(cfg, num_envs, CPU, seed=0), num_envs, (1, 84, 84), dtype=torch.uint8)
    frames = out["next", "observation"].float()
    assert frames.std() > 5  # a picture, not a blank
    assert not torch.equal(frames[:, 0], frames[:, -1])  # the cheetah moves


def test_gym_pixels_rgb_other_size_and_frame_stack():
    egl_or_skip()
    cfg = compose_config(
        ["env=halfcheetah", "env.pixels=true", "env.grayscale=false", "env.image_size=48", "env.frame_stack=2"]
    ).env
    check(make_env(cfg, 2, CPU, seed=0), 2, (6, 48, 48), dtype=torch.uint8, steps=2)


def test_gym_pixels_resized_when_rendered_at_another_size():
    """Frames rendered at another size (here the user's width/height) are resized by ResizeImage."""
    egl_or_skip()
    cfg = GymConfig(id="InvertedPendulum-v5", pixels=True, kwargs={"width": 100, "height": 60})
    check(build("gym", cfg, 2), 2, (1, 84, 84), dtype=torch.uint8, steps=2)


def test_resize_image_transform():
    resize = ResizeImage(4)
    image = torch.arange(2 * 3 * 8 * 8, dtype=torch.float32).reshape(2, 3, 8, 8) % 256
    td = resize(TensorDict({"observation": image.to(torch.uint8)}, batch_size=[2]))
    assert td["observation"].shape == (2, 3, 4, 4) and td["observation"].dtype == torch.uint8
    spec = resize.transform_observation_spec(Bounded(0, 255, shape=(2, 3, 8, 8), dtype=torch.uint8))
    assert spec.shape == (2, 3, 4, 4) and spec.dtype == torch.uint8


def test_classic_control_pixels():
    """pygame is a dependency (classic-control rendering); without it the adapter says so."""
    if importlib.util.find_spec("pygame") is not None:
        check(build("gym", GymConfig(id="CartPole-v1", pixels=True), 2), 2, (1, 84, 84), dtype=torch.uint8, steps=2)
    else:
        with pytest.raises(UserError, match="pygame"):
            build("gym", GymConfig(id="Pendulum-v1", pixels=True), 2)


def test_unknown_gym_id_is_a_user_error():
    with pytest.raises(UserError, match="registered gymnasium id"):
        build("gym", GymConfig(id="NoSuchEnv-v0"), 1)


# ---------------------------------------------------------------------------------------- dm_control
@pytest.mark.parametrize("num_envs", [1, 3])
def test_dmc_state(num_envs):
    cfg = compose_config(["env=dmc", "env.domain=cheetah", "env.task=run"]).env
    assert cfg.name == "dmc-cheetah-run"
    check(make_env(cfg, num_envs, CPU, seed=0), num_envs, (17,))  # position 8 ++ velocity 9


def test_dmc_other_domain_and_max_steps():
    env = build("dmc", DMCConfig(domain="walker", task="walk", max_steps=5), 2)
    out = check(env, 2, (24,), steps=12)  # orientations 14, height 1, velocity 9
    truncated = out["next", "truncated"].squeeze(-1)
    assert truncated[:, 4].all() and truncated[:, 9].all() and truncated.sum() == 4
    assert not out["next", "terminated"].any()


@pytest.mark.parametrize("num_envs", [1, 2])
def test_dmc_pixels(num_envs):
    egl_or_skip()
    cfg = compose_config(["env=dmc", "env.domain=cartpole", "env.task=swingup", "env.pixels=true"]).env
    out = check(make_env(cfg, num_envs, CPU, seed=0), num_envs, (1, 84, 84), dtype=torch.uint8, steps=3)
    assert out["next", "observation"].float().std() > 5


def test_dmc_seeding():
    same_seed_same_trajectory(lambda: build("dmc", DMCConfig(domain="cheetah", task="run"), 2))


def test_dmc_unknown_task_is_a_user_error():
    with pytest.raises(UserError, match="tasks of cheetah: run"):
        build("dmc", DMCConfig(domain="cheetah", task="fly"), 1)


# ---------------------------------------------------------------------------------------- robotics
ROBOTICS = [  # (id, env.achieved_goal, {key: shape}: the dict's entries, the policy's keys first)
    ("PointMaze_UMaze-v3", False, {"observation": (4,), "desired_goal": (2,), "achieved_goal": (2,)}),
    ("AntMaze_UMaze-v5", False, {"observation": (105,), "desired_goal": (2,), "achieved_goal": (2,)}),
    ("FetchReach-v4", False, {"observation": (10,), "desired_goal": (3,), "achieved_goal": (3,)}),
    ("FetchReach-v4", True, {"observation": (10,), "desired_goal": (3,), "achieved_goal": (3,)}),
]


@pytest.mark.parametrize("num_envs", [1, 3])
@pytest.mark.parametrize(
    "env_id,achieved,shapes", ROBOTICS, ids=[f"{i}{'+achieved' if a else ''}" for i, a, _ in ROBOTICS]
)
def test_robotics_keeps_the_dict(env_id, achieved, shapes, num_envs):
    """Each entry of the goal dict is a top-level key with its own float32 spec; "is_success" a bool flag; the
    policy's keys (observation_shape) are observation and desired_goal, achieved_goal too with env.achieved_goal."""
    cfg = compose_config(["env=robotics", f"env.id={env_id}", f"env.achieved_goal={str(achieved).lower()}"]).env
    assert cfg.name == env_id
    env = make_env(cfg, num_envs, CPU, seed=0)
    policy_keys = ["observation", "desired_goal", *(["achieved_goal"] if achieved else [])]
    assert observation_keys(env) == tuple(policy_keys)
    assert observation_shape(env) == {key: shapes[key] for key in policy_keys}
    out = check(env, num_envs, shapes["observation"], steps=3)
    for key, shape in shapes.items():
        assert (
            env.observation_spec[key].shape == (num_envs, *shape) and env.observation_spec[key].dtype == torch.float32
        )
        assert out["next", key].shape == (num_envs, 3, *shape) and out[key].dtype == torch.float32
    assert out["next", "is_success"].shape == (num_envs, 3, 1) and out["next", "is_success"].dtype == torch.bool


def test_robotics_achieved_goal_is_its_own_key():
    env = build("robotics", RoboticsConfig(id="FetchReach-v4", achieved_goal=True), 1)
    env.set_seed(0)
    try:
        td = env.reset()
        gripper, achieved = td["observation"][0, :3], td["achieved_goal"][0]
        assert torch.allclose(gripper, achieved)  # FetchReach: the achieved goal is the gripper position
    finally:
        env.close()


def test_robotics_compute_reward_is_the_tasks_own_batched():
    """goal_reward(env): the task's compute_reward on batches of goals, reachable under the env's transforms."""
    cfg = compose_config(["env=robotics", "env.id=FetchReach-v4", "env.frame_stack=1"]).env
    env = make_env(cfg, 2, CPU, seed=0)
    try:
        out = env.rollout(3, break_when_any_done=False)
        compute_reward = goal_reward(env)
        reward = compute_reward(out["next", "achieved_goal"], out["next", "desired_goal"], {})
        assert reward.shape == (2, 3) and reward.dtype == torch.float32
        assert torch.equal(reward, out["next", "reward"].squeeze(-1))  # the env's own rewards of these goals
        assert torch.equal(compute_reward(out["desired_goal"], out["desired_goal"], {}), torch.zeros(2, 3))
    finally:
        env.close()
    assert goal_reward(make_env(compose_config(["env=cartpole"]).env, 1, CPU, seed=0)) is None


def test_robotics_seeding():
    same_seed_same_trajectory(lambda: build("robotics", RoboticsConfig(id="PointMaze_UMaze-v3"), 2))


def test_robotics_needs_a_goal_env():
    with pytest.raises(UserError, match="goal-conditioned"):
        build("robotics", RoboticsConfig(id="CartPole-v1"), 1)


# ---------------------------------------------------------------------------------------- runs
@pytest.mark.parametrize(
    "env",
    [["env=dmc", "env.domain=cartpole", "env.task=balance"], ["env=robotics", "env.id=FetchReach-v4"]],
    ids=["dmc", "robotics"],
)
def test_tiny_ppo_run(tmp_path, env):
    summary = run_config(
        ["algo=ppo", *env, "env.num_envs=2", *TINY, "train.frames=128", "eval.steps=20"], tmp_path / "run"
    )
    assert summary["frames"] >= 128


def test_tiny_pixel_run_with_cnn(tmp_path):
    egl_or_skip()
    overrides = [
        "algo=ppo",
        "network=cnn",
        "env=halfcheetah",
        "env.pixels=true",
        "env.num_envs=2",
        *TINY,
        "train.frames=32",
        "algo.steps_per_batch=16",
        "eval.steps=8",
    ]
    summary = run_config(overrides, tmp_path / "run")
    assert summary["frames"] >= 32
