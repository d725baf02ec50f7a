"""Replays (unified.replay): a tiny trained run's greedy episodes as a Rerun recording, read
back with rerun's own reader; the training-time replays of `logger.replay_every`; user mistakes."""

from __future__ import annotations

import csv
import dataclasses
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from unified.common.errors import UserError
from unified.replay.cli import main, replay

from conftest import TINY, run_config

BIN = Path(sys.executable).parent
UNIFIED_REPLAY, RERUN = str(BIN / "unified-replay"), str(BIN / "rerun")
# a couple of batches on 2 envs: enough for a checkpoint, seconds to train
FAST = [*TINY, "env.num_envs=2", "train.frames=128", "eval.every=0", "checkpoint.every=128"]


def read(path: Path) -> tuple[Counter, dict[str, set], dict[str, list]]:
    """(temporal rows per entity, timelines per entity, static components per entity)."""
    rows, timelines, static = Counter(), {}, {}
    for chunk in RrdReader(path).stream().collect().stream():
        entity = str(chunk.entity_path)
        if chunk.is_static:
            static.setdefault(entity, []).extend(chunk.to_record_batch().schema.names)
        else:
            rows[entity] += chunk.num_rows
            timelines.setdefault(entity, set()).update(chunk.timeline_names)
    return rows, timelines, static


def column(path: Path, entity: str, name: str) -> list:
    values = []
    for chunk in RrdReader(path).stream().collect().stream():
        if str(chunk.entity_path) == entity and not chunk.is_static:
            values.extend(chunk.to_record_batch().column(name).to_pylist())
    return values


def trained(tmp_path_factory, name: str, overrides: list[str]) -> Path:
    run = tmp_path_factory.mktemp(name) / "run"
    run_config([*FAST, *overrides], run)
    return run


@pytest.fixture(scope="module")
def cartpole_ppo(tmp_path_factory) -> Path:
    return trained(tmp_path_factory, "ppo", ["env=cartpole", "algo=ppo"])


def test_cartpole_ppo_replay_holds_observation_scene_action_reward_and_value(cartpole_ppo):
    path, episodes = replay(cartpole_ppo, episodes=2)
    assert path == cartpole_ppo / "replay.rrd"
    rows, timelines, static = read(path)
    steps = [len(e.steps) for e in episodes]
    actions = sum(steps)
    states = actions + len(episodes)  # each episode also shows the state it ended in
    assert all(e.end in ("terminated", "truncated") for e in episodes)
    for entity in ("/replay/action", "/replay/reward", "/replay/return", "/replay/value", "/replay/policy"):
        assert rows[entity] == actions, entity
    for entity in (
        "/replay/observation/bars",
        "/replay/observation/values",
        "/replay/scene/cart",
        "/replay/scene/pole",
    ):
        assert rows[entity] == states, entity
    assert rows["/replay/events"] == 1 + 2 * len(episodes)  # what was replayed, then each episode's start and end
    assert {"step", "episode"} <= timelines["/replay/action"]
    assert "/replay/scene/track" in static
    # one step timeline through the episodes: episode 0 at 0..T0, episode 1 right after it
    assert column(path, "/replay/scene/cart", "step") == list(range(states))
    returns = [v[0] for v in column(path, "/replay/return", "Scalars:scalars")]
    assert returns[steps[0] - 1] == episodes[0].episode_return and returns[-1] == episodes[1].episode_return
    assert len(RrdReader(path).blueprints()) == 1


def test_recording_passes_rerun_verify_and_default_out_never_overwrites(cartpole_ppo, tmp_path):
    first, _ = replay(cartpole_ppo)
    second, _ = replay(cartpole_ppo / "checkpoints" / (cartpole_ppo / "checkpoints" / "latest").read_text().strip())
    assert first.exists() and second.name.startswith("replay_") and second.parent == cartpole_ppo
    done = subprocess.run([RERUN, "rrd", "verify", str(second)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    with pytest.raises(UserError, match="already exists"):
        replay(cartpole_ppo, out=str(second))


def test_dqn_replay_has_q_values(tmp_path_factory):
    run = trained(tmp_path_factory, "dqn", ["env=cartpole", "algo=dqn", "algo.learning_starts=64"])
    path, (episode,) = replay(run, out=str(run / "dqn.rrd"))
    rows, _, _ = read(path)
    assert rows["/replay/q_values"] == len(episode.steps) == rows["/replay/value"]
    assert episode.layout.value_label == "max_a Q(s, a)"
    q = column(path, "/replay/q_values", "BarChart:values")
    assert len(q) == len(episode.steps) and q[0][0]["shape"] == [2]  # one bar per action


def test_catch_replay_shows_the_stacked_frames_the_agent_saw(tmp_path_factory):
    run = trained(tmp_path_factory, "catch", ["env=catch", "algo=ppo", "network=cnn", "env.size=40"])
    path, (episode,) = replay(run, max_steps=30)
    assert episode.end == "cut at max_steps=30" and len(episode.steps) == 30
    rows, _, _ = read(path)
    assert rows["/replay/observation/image"] == rows["/replay/scene/image"] == 31
    (fmt, *_) = column(path, "/replay/observation/image", "Image:format")
    assert (fmt[0]["width"], fmt[0]["height"]) == (3 * 40 + 2 * 2, 40)  # 3 frames side by side, 2-px gaps


def test_ballbalance_replay_moves_its_bodies_in_3d(tmp_path_factory):
    pytest.importorskip("mujoco", reason="BallBalance needs MuJoCo")  # transforms need no GL: never skipped for EGL
    run = trained(tmp_path_factory, "ballbalance", ["env=ballbalance", "algo=ppo"])
    path, (episode,) = replay(run, max_steps=40)
    rows, timelines, static = read(path)
    shown = len(episode.steps) + 1
    assert rows["/replay/scene/platform"] == rows["/replay/scene/ball"] == shown  # a pose per step
    assert any(n.startswith("Transform3D:") for n in column_names(path, "/replay/scene/ball"))
    assert any(n.startswith("Boxes3D:") for n in static["/replay/scene/platform/platform"])
    assert any(n.startswith("Ellipsoids3D:") for n in static["/replay/scene/ball/ball"])
    assert any(n.startswith("ViewCoordinates:") for n in static["/replay/scene"])
    assert rows["/replay/value"] == len(episode.steps)


@pytest.mark.parametrize("env_id,size", [("FetchReach-v4", 3), ("PointMaze_UMaze-v3", 2)])
def test_a_goal_env_replay_shows_its_goals(tmp_path_factory, env_id, size):
    """The desired and achieved goals as series and as points in the 3-D scene (a maze's on its floor), and the
    success flag of each step."""
    pytest.importorskip("gymnasium_robotics", reason="gymnasium-robotics is not installed")
    run = trained(tmp_path_factory, "goal", ["env=robotics", f"env.id={env_id}", "algo=ppo", "env.max_steps=15"])
    path, (episode,) = replay(run, max_steps=15)
    rows, _, static = read(path)
    shown = len(episode.steps) + 1  # each step's state and the final one
    assert episode.layout.goal_keys == ["desired_goal", "achieved_goal"] and episode.layout.goal_sizes == [size] * 2
    for key in ("desired_goal", "achieved_goal"):
        assert rows[f"/replay/goal/{key}"] == rows[f"/replay/scene/{key}"] == shown
        assert any(n.startswith("SeriesLines:") for n in static[f"/replay/goal/{key}"])
    assert rows["/replay/success"] == len(episode.steps)
    points = column(path, "/replay/scene/desired_goal", "Points3D:positions")
    goal = episode.steps[0].goals["desired_goal"]
    assert points[0][0][:size] == pytest.approx(list(goal)) and len(points[0][0]) == 3


def column_names(path: Path, entity: str) -> set[str]:
    names = set()
    for chunk in RrdReader(path).stream().collect().stream():
        if str(chunk.entity_path) == entity:
            names.update(chunk.to_record_batch().schema.names)
    return names


def every_algorithm():
    from unified.algorithms import ALGORITHMS

    for entry in ALGORITHMS.entries():
        if entry.target.needs_demonstrations:
            continue
        env = ["env=cartpole"] if entry.target.supports_discrete() else ["env=gym", "env.id=Pendulum-v1"]
        if "learning_starts" in {f.name for f in dataclasses.fields(entry.config)}:
            env.append("algo.learning_starts=64")  # learn within the tiny budget
        yield pytest.param(entry.name, env, id=entry.name)


@pytest.mark.parametrize("algo,env", list(every_algorithm()))
def test_every_algorithm_replays(tmp_path, algo, env):
    """Registered algorithms replay greedily, with a value estimate wherever they have a critic."""
    run = tmp_path / "run"
    run_config([*FAST, f"algo={algo}", *env], run)
    path, (episode,) = replay(run, max_steps=25)
    rows, _, _ = read(path)
    assert rows["/replay/action"] == rows["/replay/reward"] == len(episode.steps) > 0
    if episode.layout.value_label is not None:
        assert rows["/replay/value"] == len(episode.steps)
    if algo in ("ppo", "a2c", "dqn", "ddpg", "td3", "sac"):
        assert episode.layout.value_label is not None, algo


def test_training_replays_sit_on_the_learning_curves_timelines_and_change_nothing(tmp_path):
    base = ["env=cartpole", *TINY, "env.num_envs=2", "train.frames=256", "eval.every=128", "logger=rerun"]
    run_config([*base, "logger.replay_every=128"], tmp_path / "with")
    run_config(base, tmp_path / "without")
    path = tmp_path / "with" / "recording.rrd"
    rows, timelines, static = read(path)
    assert rows["/replay/events"] == 2 * 2  # replays at 128 and 256 frames: a start and an end each
    for entity in (
        "/replay/action",
        "/replay/observation/bars",
        "/replay/scene/cart",
        "/replay/return",
        "/replay/value",
    ):
        assert {"frames", "train_time", "step", "episode"} <= timelines[entity], entity
    assert sorted(set(column(path, "/replay/action", "frames"))) == [128, 256]
    steps = column(path, "/replay/scene/cart", "step")
    assert steps == list(range(len(steps)))  # the second replay continues the step timeline
    assert rows["/reward/eval"] > 0 and "/replay/scene/track" in static
    assert subprocess.run([RERUN, "rrd", "verify", str(path)], capture_output=True, timeout=120).returncode == 0

    def metrics(run):
        with open(run / "metrics.csv") as fh:
            return [(r["frames"], r["reward"]) for r in csv.DictReader(fh)]

    assert metrics(tmp_path / "with") == metrics(tmp_path / "without")  # replays leave the training stream alone
    assert not (tmp_path / "without" / "replay.rrd").exists()
    without, _, _ = read(tmp_path / "without" / "recording.rrd")
    assert not any(e.startswith("/replay") for e in without)  # off by default


def test_replay_every_needs_the_rerun_logger(tmp_path):
    with pytest.raises(UserError, match="logger=rerun"):
        run_config(["env=cartpole", *FAST, "logger.replay_every=64"], tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("case", ["missing path", "corrupt checkpoint"])
def test_cli_mistakes_are_one_line_and_exit_2(cartpole_ppo, tmp_path, case):
    if case == "missing path":
        target = tmp_path / "nowhere"
    else:
        target = tmp_path / "run"
        shutil.copytree(cartpole_ppo, target)
        for state in target.glob("checkpoints/ckpt_*/state.pt"):
            state.write_bytes(b"not a checkpoint")
    before = set(target.glob("*.rrd"))
    done = subprocess.run([UNIFIED_REPLAY, str(target)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("unified-replay: error:"), done.stderr
    assert ("no such file" if case == "missing path" else "corrupt") in lines[0]
    assert set(target.glob("*.rrd")) == before  # nothing written


@pytest.mark.parametrize(
    "case", ["no config.yaml", "unreadable config.yaml", "unknown option", "bad episodes", "out exists", "no argument"]
)
def test_more_mistakes_in_process(cartpole_ppo, tmp_path, capsys, case):
    run = tmp_path / "run"
    args = {
        "no config.yaml": [str(tmp_path)],
        "unknown option": [str(cartpole_ppo), "episode=2"],
        "bad episodes": [str(cartpole_ppo), "episodes=0"],
        "out exists": [str(cartpole_ppo), f"out={tmp_path / 'x.rrd'}"],
        "unreadable config.yaml": [str(run)],
        "no argument": [],
    }[case]
    (tmp_path / "x.rrd").write_bytes(b"")
    if case == "unreadable config.yaml":
        shutil.copytree(cartpole_ppo, run)
        (run / "config.yaml").write_text("env: [unclosed")
    with pytest.raises(SystemExit) as exit_:
        main(args)
    assert exit_.value.code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("unified-replay: error:"), lines
