"""Driving (thesis 4.6 on pymunk, unified/envs/driving.py): specs, seeded layouts, and the
collision, sidewalk, opposite-lane, goal and time-limit events set up by hand."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from unified.common.errors import UserError
from unified.envs import make_env
from unified.envs.driving import CAR, GREY, DrivingConfig, DrivingEnv

from conftest import TINY, compose_config, run_config
from conftest import step_envs as step  # one step of every env

ACCELERATE, LEFT, RIGHT, BRAKE = range(4)


def make(num_envs=1, seed=0, **fields) -> DrivingEnv:
    env = DrivingEnv(num_envs, DrivingConfig(name="driving", **fields))
    env.set_seed(seed)
    env.reset()
    return env


@pytest.mark.parametrize("num_envs", [1, 3])
def test_check_env_specs(num_envs):
    env = DrivingEnv(num_envs)
    env.set_seed(0)
    check_env_specs(env)
    obs = env.reset()["observation"]
    assert obs.shape == (num_envs, 1, 84, 84) and obs.dtype == torch.uint8


def rollout(seed: int, steps: int = 40):
    env = DrivingEnv(2)
    env.set_seed(seed)
    actions = iter(torch.tensor([[ACCELERATE, ACCELERATE]] * 15 + [[LEFT, RIGHT]] * 5 + [[ACCELERATE, BRAKE]] * 20))
    out = env.rollout(steps, policy=lambda td: td.set("action", next(actions)), break_when_any_done=False)
    return env, out


def test_same_seed_same_trajectory_different_seed_differs():
    (ea, a), (eb, b), (ec, c) = rollout(3), rollout(3), rollout(4)
    assert torch.equal(ea.obstacles, eb.obstacles)
    assert torch.equal(a["observation"], b["observation"]) and torch.equal(a["next", "reward"], b["next", "reward"])
    assert not torch.equal(ea.obstacles, ec.obstacles)
    assert not torch.equal(a["observation"], c["observation"])


def test_layout_one_parked_car_per_stretch_at_a_kerb_and_partial_reset_redraws_only_that_env():
    env = make(3, num_obstacles=4)
    x, y = env.obstacles[..., 0], env.obstacles[..., 1]
    assert (x[:, 1:] - x[:, :-1] > env.car_length).all()  # never two side by side: a way past exists
    assert (x > env.obstacle_zone[0]).all() and (x < env.cfg.street_length - env.obstacle_zone[1]).all()
    assert (
        (y.abs() > env.cfg.lane_width - env.car_width / 2 - 0.5) & (y.abs() < env.cfg.lane_width - env.car_width / 2)
    ).all()
    before = env.obstacles.clone()
    env.reset(TensorDict({"_reset": torch.tensor([[False], [True], [False]])}, batch_size=[3]))
    assert torch.equal(env.obstacles[[0, 2]], before[[0, 2]]) and not torch.equal(env.obstacles[1], before[1])


def test_hard_collision_with_a_parked_car_ends_the_episode():
    env = make(1, num_obstacles=1)
    ox, oy = env.obstacles[0, 0].tolist()
    env.place_car(0, ox - env.car_length - 0.3, oy, speed=10.0)
    reward, terminated, truncated, _ = step(env, ACCELERATE)
    assert env.impulse[0] > env.cfg.crash_impulse
    assert terminated.item() and not truncated.item()
    assert reward.item() < -env.cfg.crash_impulse * env.cfg.collision_weight + 2.0  # the impulse dominates


def test_crashing_does_not_pay():
    """Only accelerating (into the first parked car in the lane, then again after the reset) must
    score below standing still (0): otherwise the crash-and-restart loop beats learned driving."""
    env = DrivingEnv(4)
    env.set_seed(0)
    out = env.rollout(
        300,
        policy=lambda td: td.set("action", torch.full((4,), ACCELERATE)),
        break_when_any_done=False,
        auto_reset=True,
    )
    assert out["next", "terminated"].sum() >= 4  # it does crash (or reach the goal) repeatedly
    assert out["next", "reward"].sum() < 0.0


def test_gentle_collision_is_penalised_but_does_not_end_the_episode():
    env = make(1, num_obstacles=1)
    ox, oy = env.obstacles[0, 0].tolist()
    env.place_car(0, ox - env.car_length - 0.05, oy, speed=1.5)
    reward, terminated, _, _ = step(env, BRAKE)
    assert 0.0 < env.impulse[0] <= env.cfg.crash_impulse
    assert not terminated.item()
    assert reward.item() < 0.0


def test_driving_into_the_building_wall_is_a_crash():
    env = make(1, num_obstacles=0)
    edge = env.cfg.lane_width + env.cfg.sidewalk_width
    env.place_car(0, 50.0, -edge + env.car_length / 2 + 0.3, heading=-math.pi / 2, speed=10.0)
    _, terminated, _, _ = step(env, ACCELERATE)
    assert terminated.item() and env.impulse[0] > env.cfg.crash_impulse


def reward_at(y: float, **fields) -> tuple[float, DrivingEnv]:
    """The reward of one braking step from (40 m, y) at 6 m/s on an empty street."""
    env = make(1, num_obstacles=0, **fields)
    env.place_car(0, 40.0, y, speed=6.0)
    reward, terminated, _, _ = step(env, BRAKE)
    assert not terminated.item()
    return reward.item(), env


def test_sidewalk_and_opposite_lane_are_penalised_per_step():
    cfg = DrivingConfig(name="driving")
    own, env = reward_at(-cfg.lane_width / 2)
    assert env.sidewalk[0] == 0 and env.opposite[0] == 0
    sidewalk, env = reward_at(-(cfg.lane_width + cfg.sidewalk_width / 2))
    assert env.sidewalk[0] == 1.0
    opposite, env = reward_at(cfg.lane_width / 2)
    assert env.opposite[0] == 1.0
    assert sidewalk == pytest.approx(own - cfg.sidewalk_weight, abs=1e-4)
    assert opposite == pytest.approx(own - cfg.opposite_weight, abs=1e-4)
    straddling, env = reward_at(0.0)  # half the car over the centre line
    assert env.opposite[0] == 0.5 and straddling == pytest.approx(own - cfg.opposite_weight / 2, abs=1e-4)


def test_progress_and_speed_are_rewarded():
    env = make(1, num_obstacles=0)
    env.place_car(0, 30.0, -env.cfg.lane_width / 2, speed=8.0)
    reward, _, _, _ = step(env, ACCELERATE)
    speed = 8.0 + env.cfg.accel * env.cfg.dt
    expected = env.cfg.progress_weight * speed * env.cfg.dt + env.cfg.speed_weight * speed
    assert reward.item() == pytest.approx(expected, rel=1e-3)


def test_reaching_the_goal_line_ends_the_episode_with_the_bonus():
    env = make(2, num_obstacles=0)
    length = env.cfg.street_length
    env.place_car(0, length - 0.5, -env.cfg.lane_width / 2, speed=10.0)
    env.place_car(1, length - 3.0, -env.cfg.lane_width / 2, speed=10.0)
    reward, terminated, _, _ = step(env, ACCELERATE, ACCELERATE)
    assert terminated.tolist() == [True, False]
    assert reward[0] > env.cfg.goal_reward and reward[1] < env.cfg.goal_reward


def test_time_limit_truncates():
    env = make(1, max_steps=4)
    for _ in range(3):
        _, _, truncated, _ = step(env, BRAKE)
        assert not truncated.item()
    _, terminated, truncated, _ = step(env, BRAKE)
    assert truncated.item() and not terminated.item()


def test_turning_needs_speed_and_turns_the_right_way():
    env = make(2, num_obstacles=0)
    step(env, LEFT, RIGHT)
    assert env.pose[:, 2].abs().max() == 0  # standing still: no turning on the spot
    env.place_car(0, 30.0, -1.75, speed=8.0)
    env.place_car(1, 30.0, -1.75, speed=8.0)
    step(env, LEFT, RIGHT)
    assert env.pose[0, 2] > 0 > env.pose[1, 2]  # left is counter-clockwise (towards the opposite lane)


def test_frame_and_render_show_the_car():
    env = make(1)
    obs = env._observe()
    assert obs.shape == (1, 1, 84, 84)
    car_pixels = int((obs == GREY[CAR]).sum())
    expected = (env.car_length / env.res_x) * (env.car_width / env.res_y)  # ~13.5 x 12 pixels
    assert 0.7 * expected < car_pixels < 1.3 * expected
    image = env.render(0, scale=2)
    assert image.shape == (168, 336, 3) and image.dtype.name == "uint8"


def test_bad_layout_is_a_user_error():
    with pytest.raises(UserError):
        DrivingEnv(1, DrivingConfig(name="driving", num_obstacles=50))


def test_config_composes_and_stacks_three_frames():
    cfg = compose_config(["env=driving"])
    assert cfg.env.frame_stack == 3 and cfg.env.max_steps == 300
    env = make_env(cfg.env, 2, torch.device("cpu"), seed=0)
    assert env.reset()["observation"].shape == (2, 3, 84, 84)


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
def test_runs_on_cuda():
    env = DrivingEnv(4, device="cuda")
    env.set_seed(0)
    check_env_specs(env)
    assert env.rollout(10)["observation"].device.type == "cuda"


def test_tiny_ppo_run_on_driving(tmp_path):
    """The whole platform on Driving: 3 stacked 84x84 frames, collector, CNN, evaluation."""
    summary = run_config(
        [
            "env=driving",
            "env.num_envs=4",
            "algo=ppo",
            "algo.steps_per_batch=16",
            "network=cnn",
            "network.hidden=[64]",
            *TINY,
        ],
        tmp_path / "run",
    )
    assert summary["frames"] >= 512 and summary["eval"]["evaluations"] > 0
