"""Catch (thesis 4.3, unified/envs/catch.py): specs, seeding, the reward and ending rules set up
by hand, the frames, the config, and a learning test (PPO with the CNN beats a random policy)."""

from __future__ import annotations

import csv

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from unified.common.errors import UserError
from unified.envs import make_env
from unified.envs.catch import CatchEnv
from unified.networks.cnn import CNNNetwork as CNN

from conftest import TINY, compose_config, run_config
from conftest import step_envs as step  # one step of every env

SMALL = dict(size=20, ball_size=2, ball_speed=2, bar_height=6, bar_width=2, bar_speed=2, end_score=3)


def small_env(num_envs=2, **kwargs) -> CatchEnv:
    env = CatchEnv(num_envs, **{**SMALL, **kwargs})
    env.set_seed(0)
    env.reset()
    return env


@pytest.mark.parametrize("num_envs", [1, 4])
def test_check_env_specs(num_envs):
    env = CatchEnv(num_envs)
    env.set_seed(0)
    check_env_specs(env)
    obs = env.reset()["observation"]
    assert obs.shape == (num_envs, 1, 80, 80) and obs.dtype == torch.uint8


def rollout(seed: int, steps: int = 60):
    env = CatchEnv(3, **SMALL)
    env.set_seed(seed)
    actions = iter(torch.arange(steps * 3).reshape(steps, 3) % 3)  # fixed, varied actions
    # end_score=3: episodes end and restart within the rollout, so partial resets are covered too
    return env.rollout(steps, policy=lambda td: td.set("action", next(actions)), break_when_any_done=False)


def test_same_seed_same_trajectory_different_seed_differs():
    a, b, c = rollout(7), rollout(7), rollout(8)
    assert torch.equal(a["observation"], b["observation"]) and torch.equal(a["next", "reward"], b["next", "reward"])
    assert not torch.equal(a["observation"], c["observation"])


def test_caught_ball_scores_plus_one_missed_ball_minus_one_then_respawns():
    env = small_env(2)
    env.ball_x[:] = env.bar_width + env.ball_speed  # reaches the bar column on the next step
    env.ball_y[:] = torch.tensor([8, 0])
    env.bar_y[:] = torch.tensor([6, 12])  # env 0: rows 6..11 overlap the ball's 8..9; env 1: rows 12..17 miss 0..1
    reward, terminated, _, obs = step(env, 0, 0)
    assert reward.tolist() == [1.0, -1.0] and not terminated.any()
    assert env.score.tolist() == [1, -1]
    # the ball is drawn touching the bar on the frame of the catch
    assert obs[0, 0, 8:10, env.bar_width : env.bar_width + 2].eq(255).all()
    reward, _, _, _ = step(env, 0, 0)
    assert reward.tolist() == [0.0, 0.0]
    assert env.ball_x.tolist() == [env.spawn_x, env.spawn_x]  # new balls at the right edge


def test_ball_overlapping_the_bar_by_one_row_counts_as_caught():
    env = small_env(2)
    env.ball_x[:] = env.bar_width + 1
    env.ball_y[:] = torch.tensor([5, 12])  # ball rows 5..6 / 12..13
    env.bar_y[:] = torch.tensor([6, 6])  # bar rows 6..11: env 0 touches by row 6, env 1 misses by row 12
    reward, _, _, _ = step(env, 0, 0)
    assert reward.tolist() == [1.0, -1.0]


def test_bar_moves_by_bar_speed_and_stays_on_screen():
    env = small_env(3)
    env.bar_y[:] = 6
    step(env, 0, 1, 2)
    assert env.bar_y.tolist() == [6, 4, 8]
    env.bar_y[:] = torch.tensor([0, 1, 13])
    step(env, 1, 1, 2)
    assert env.bar_y.tolist() == [0, 0, 14]  # clamped to [0, size - bar_height]


def test_episode_ends_at_plus_or_minus_end_score_and_resets_only_that_env():
    env = small_env(3)
    env.score[:] = torch.tensor([2, -2, 0])
    env.ball_x[:] = env.bar_width + 1
    env.ball_y[:] = torch.tensor([8, 0, 0])
    env.bar_y[:] = torch.tensor([6, 12, 12])
    reward, terminated, truncated, _ = step(env, 0, 0, 0)
    assert reward.tolist() == [1.0, -1.0, -1.0]
    assert terminated.tolist() == [True, True, False] and not truncated.any()
    # TorchRL's partial reset (what step_and_maybe_reset does): only the finished envs start again
    ball_x = env.ball_x.clone()
    after = env.reset(TensorDict({"_reset": terminated.unsqueeze(-1)}, batch_size=env.batch_size))
    assert env.score.tolist() == [0, 0, -1]
    assert env.ball_x[2] == ball_x[2] and env.ball_x[:2].eq(env.spawn_x).all()
    assert not after["done"].any()


def test_time_limit_truncates():
    env = small_env(2, max_steps=3)
    env.ball_y[:] = 0
    env.bar_y[:] = 14
    for _ in range(2):
        _, terminated, truncated, _ = step(env, 0, 0)
        assert not truncated.any()
    _, terminated, truncated, _ = step(env, 0, 0)
    assert truncated.all() and not terminated.any()


def test_frame_shows_exactly_ball_and_bar():
    env = small_env(1)
    env.ball_x[:], env.ball_y[:], env.bar_y[:] = 11, 4, 10
    frame = env._draw()[0, 0]
    expected = torch.zeros(20, 20, dtype=torch.uint8)
    expected[4:6, 11:13] = 255
    expected[10:16, 0:2] = 255
    assert torch.equal(frame, expected)
    image = env.render(0)
    assert image.shape == (20, 20, 3) and image.dtype.name == "uint8"
    assert (image[..., 0] == expected.numpy()).all()


def test_bad_sizes_are_user_errors():
    with pytest.raises(UserError):
        CatchEnv(1, size=10, ball_size=10)
    with pytest.raises(UserError):
        CatchEnv(1, ball_speed=0)


def test_config_composes_with_thesis_frame_stack():
    cfg = compose_config(["env=catch"])
    assert (cfg.env.size, cfg.env.end_score, cfg.env.frame_stack) == (80, 25, 3)
    env = make_env(cfg.env, 2, torch.device("cpu"), seed=0)
    assert env.reset()["observation"].shape == (2, 3, 80, 80)


@pytest.mark.cuda
@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
def test_runs_on_cuda():
    env = CatchEnv(8, device="cuda")
    env.set_seed(0)
    check_env_specs(env)
    assert env.rollout(10)["observation"].device.type == "cuda"


# --------------------------------------------------------------------------- learning
LEARN_ENV = [
    "env=catch",
    "env.size=36",
    "env.ball_size=3",
    "env.bar_height=8",
    "env.bar_speed=3",
    "env.frame_stack=1",
    "env.num_envs=16",
]
WINDOW = 200


def random_policy_window_reward(seed: int, windows: int = 4) -> float:
    """Mean window reward of uniformly random actions on the learning test's Catch."""
    env = CatchEnv(16, size=36, ball_size=3, bar_height=8, bar_speed=3)
    env.set_seed(seed)
    torch.manual_seed(seed)
    rollout = env.rollout(WINDOW * windows, break_when_any_done=False)  # no policy: random actions
    return float(rollout["next", "reward"].squeeze(-1).reshape(16, windows, WINDOW).sum(-1).mean())


@pytest.mark.learning
def test_ppo_cnn_learns_catch(tmp_path):
    """PPO with the Nature CNN on a smaller Catch (36x36: the smallest screen the Nature CNN's
    8/4, 4/2, 3/1 convolutions accept; ball 3 px, bar 8 px; one frame, since the ball moves in a
    straight line) for 32k frames (~30 s here alone, ~60 s on a loaded machine). A random policy
    scores about -5 per 200-step window (a ball every 17 steps, ~30% caught); a perfect one about
    +12. The mean of the last three windows must beat the random level by 6 or more: seed 0
    reaches +6.0 (seeds 1 and 2, tried while tuning, +10.6 and +10.5)."""
    overrides = [
        *LEARN_ENV,
        "algo=ppo",
        "algo.lr=1e-3",
        "network=cnn",
        "network.hidden=[256]",
        "train.frames=32000",
        f"metrics.window={WINDOW}",
        "eval.every=0",
        "checkpoint.every=1000000",
        "progress=none",
        "seed=0",
    ]
    run_config(overrides, tmp_path / "run")
    with open(tmp_path / "run" / "metrics.csv") as fh:
        rewards = [float(r["reward"]) for r in csv.DictReader(fh)]
    random_level = random_policy_window_reward(seed=0)
    learned = sum(rewards[-3:]) / 3
    assert random_level < -2.0, f"random policy scored {random_level:.2f}: the task is easier than intended"
    assert learned > random_level + 6.0, f"PPO's last windows {rewards[-3:]} vs random {random_level:.2f}"


def test_tiny_dqn_run_on_catch(tmp_path):
    """The whole platform on Catch: frame stacking, collector, replay of uint8 frames, CNN."""
    summary = run_config(
        [
            "env=catch",
            "env.size=36",
            "env.num_envs=4",
            "algo=dqn",
            "algo.learning_starts=64",
            "algo.batch_size=32",
            "network=cnn",
            "network.hidden=[64]",
            *TINY,
        ],
        tmp_path / "run",
    )
    assert summary["frames"] >= 512 and summary["windows"] > 0


# --------------------------------------------------------------------------- the thesis's max (27)
def perfect_policy_windows(num_envs: int, random_steps: int, windows: int, seed: int = 0) -> list[float]:
    """Window rewards (mean over streams, as docs/metrics.md) of a policy that always centres the
    bar on the ball, after `random_steps` steps of random actions (which desynchronise the streams'
    episode ends, as learning does), with TorchRL's partial resets as the collector does them."""
    env = CatchEnv(num_envs)
    env.set_seed(seed)
    env.reset()
    gen = torch.Generator().manual_seed(seed)
    sums, out = torch.zeros(num_envs), []
    for t in range(random_steps + windows * 1000):
        if t < random_steps:
            action = torch.randint(0, 3, (num_envs,), generator=gen)
        else:
            ball, bar = env.ball_y + env.ball_size // 2, env.bar_y + env.bar_height // 2
            action = torch.where(ball < bar - 2, 1, torch.where(ball > bar + 2, 2, 0))
        reward, terminated, _, _ = step(env, *action.tolist())
        if terminated.any():
            env.reset(TensorDict({"_reset": terminated.unsqueeze(-1)}, batch_size=env.batch_size))
        sums += reward
        if (t + 1) % 1000 == 0:
            if t >= random_steps:
                out.append(float(sums.mean()))
            sums.zero_()
    return out


def test_a_perfect_policy_reaches_the_thesis_max_of_27_in_about_a_third_of_its_windows():
    """A ball ends every 38 steps (37 steps from x=76 to the bar at 2 px per step, then one step to
    respawn; an episode's end shortens that gap to 37), so a 1000-step window holds 26 or 27 ball
    ends: a perfect policy averages ~26.34 and scores 27 whenever the window's first ball end falls in
    its first ~12 steps. With 16 streams the mean reaches 27 only when every stream does in the same
    window, which still happens often: the streams' phases differ only by their numbers of episode
    ends, a few steps. Measured (also at 32 envs): ~34% of windows at 27 in sync, ~24-26% after 30k
    random steps."""
    one = perfect_policy_windows(1, random_steps=0, windows=12)
    assert max(one) == 27.0 and min(one) == 26.0 and 26.2 < sum(one) / len(one) < 26.5
    many = perfect_policy_windows(16, random_steps=5000, windows=12)
    assert max(many) == 27.0 and sum(w == 27.0 for w in many) >= 2


# --------------------------------------------------------------------------- encoders
def test_cnn_encoders_and_downsampling_on_catch_frames():
    from unified.networks.cnn import ConvEncoder, NatureEncoder

    nature = compose_config(["env=catch", "network=cnn"]).network
    assert (nature.encoder, nature.downsample) == ("nature", 1)  # the default stays the Nature stack
    obs = make_env(compose_config(["env=catch", "env.frame_stack=1"]).env, 2, torch.device("cpu"), seed=0).reset()[
        "observation"
    ]
    sizes = {}
    for encoder, downsample in (("nature", 1), ("nips", 1), ("nips", 2), ("nature", 2)):
        cfg = compose_config(
            ["env=catch", "network=cnn", f"network.encoder={encoder}", f"network.downsample={downsample}"]
        ).network
        module = CNN.build(cfg, (1, 80, 80), 3, "logits")
        assert module(TensorDict({"observation": obs}, batch_size=[2]))["logits"].shape == (2, 3)
        sizes[encoder, downsample] = sum(p.numel() for p in module.parameters())
    assert sizes["nips", 2] < sizes["nips", 1] < sizes["nature", 1]
    # 80x80 -> 19x19x16 -> 8x8x32 (nips); pooled to 40x40: -> 9x9x16 -> 3x3x32
    assert ConvEncoder((1, 80, 80), [(16, 8, 4), (32, 4, 2)]).out_features == 2048
    assert ConvEncoder((1, 80, 80), [(16, 8, 4), (32, 4, 2)], downsample=2).out_features == 288
    assert NatureEncoder((3, 80, 80)).out_features == 64 * 6 * 6


def test_frame_pool_is_average_pooling():
    """FramePool (the encoders' downsampling) gives nn.AvgPool2d's values: uint8 frames scaled to
    [0, 1] as the convs see them, float inputs as they are, sizes that do not divide by k cut."""
    from torch import nn

    from unified.fast.acting import FramePool

    torch.manual_seed(0)
    for k, shape in ((2, (5, 3, 80, 80)), (3, (2, 7, 1, 83, 85)), (2, (4, 2, 41, 40))):
        frames = torch.randint(0, 256, shape, dtype=torch.uint8)
        flat = frames.reshape(-1, *shape[-3:]).float()
        expected = nn.AvgPool2d(k)(flat / 255.0).reshape(*shape[:-2], *nn.AvgPool2d(k)(flat).shape[-2:])
        torch.testing.assert_close(FramePool(k)(frames), expected)
        torch.testing.assert_close(FramePool(k)(flat), nn.AvgPool2d(k)(flat))


def test_bad_encoder_settings_are_user_errors():
    for override, shape in (
        ("network.encoder=resnet", (1, 80, 80)),
        ("network.downsample=0", (1, 80, 80)),
        ("network.downsample=8", (1, 80, 80)),
    ):
        cfg = compose_config(["env=catch", "network=cnn", override]).network
        with pytest.raises(UserError):
            CNN.build(cfg, shape, 3, "logits")
