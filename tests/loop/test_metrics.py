"""The thesis's metrics (4.1) against reward streams computed by hand."""

from __future__ import annotations

import math

import numpy as np

from unified.metrics import BestWindow, ReturnTarget, RewardWindows, mean_step_ms

from conftest import run_config


def seconds(steps, start=0.0, dt=0.5):
    return start + dt * np.arange(1, steps + 1)


def test_single_env_windows_are_the_thesis_sums():
    w = RewardWindows(num_envs=1, window=4)
    closed = w.add(np.array([[1, 2, 3, 4, 5, 6, 7, 8, 9]]), seconds(9))
    assert [c.reward for c in closed] == [10.0, 26.0]
    assert [c.frames for c in closed] == [4, 8]
    assert [c.seconds for c in closed] == [2.0, 4.0]  # the clock at the window's last step
    assert w.open_steps == 1 and w.open_sums.tolist() == [9.0]  # partial window: not a window


def test_windows_span_batches():
    w = RewardWindows(num_envs=1, window=4)
    assert w.add(np.array([[1, 1, 1]]), seconds(3)) == []
    closed = w.add(np.array([[1, 5, 5, 5, 5]]), seconds(5, start=10))
    assert [c.reward for c in closed] == [4.0, 20.0]
    assert [c.frames for c in closed] == [4, 8]
    assert closed[0].seconds == 10.5


def test_n_envs_average_the_per_stream_sums():
    # two streams, window of 3 of each stream's own steps: window = 6 interactions in total
    rewards = np.array([[1, 0, 1, 0, 0, 0], [1, 1, 1, 1, 1, 1]])
    closed = RewardWindows(num_envs=2, window=3).add(rewards, seconds(6))
    assert [c.reward for c in closed] == [(2 + 3) / 2, (0 + 3) / 2]
    assert [c.frames for c in closed] == [6, 12]


def test_cartpole_seed_protocol_perfect_window_is_750():
    # 200-step episodes, +1 per step, -50 on the ending step, 4 envs in lockstep
    stream = np.ones(1000)
    stream[199::200] -= 50
    closed = RewardWindows(num_envs=4, window=1000).add(np.tile(stream, (4, 1)), seconds(1000))
    assert len(closed) == 1 and closed[0].reward == 750.0 and closed[0].frames == 4000


def test_best_window_keeps_the_first_of_ties():
    w = RewardWindows(num_envs=1, window=2)
    best = BestWindow()
    for c in w.add(np.array([[1, 1, 3, 3, 2, 2, 3, 3]]), seconds(8)):
        best.update(c)
    s = best.summary()
    assert s == {"max_reward": 6.0, "steps_to_max": 4, "time_to_max": 2.0}


def test_state_round_trip_continues_identically():
    rewards = np.arange(20, dtype=float).reshape(2, 10)
    a = RewardWindows(2, 3)
    first = a.add(rewards[:, :4], seconds(4))
    b = RewardWindows(2, 3)
    b.load_state_dict(a.state_dict())
    assert [c.reward for c in a.add(rewards[:, 4:], seconds(6))] == [
        c.reward for c in b.add(rewards[:, 4:], seconds(6))
    ]
    assert first[0].reward == ((0 + 1 + 2) + (10 + 11 + 12)) / 2


def test_mean_step_duration():
    assert mean_step_ms(3.0, 1500) == 2.0
    assert mean_step_ms(0.0, 0) is None


def test_return_target_uses_the_last_episodes_in_order_and_records_the_first_reach():
    target = ReturnTarget(475.0, episodes=3)
    target.add_train([500.0, 500.0], frames=100, seconds=1.0)  # only 2 episodes: not judged yet
    assert target.train is None
    target.add_train([400.0], frames=200, seconds=2.0)  # mean(500, 500, 400) = 466.7
    assert target.train is None
    target.add_train([500.0, 200.0], frames=300, seconds=3.0)  # (500, 400, 500) = 466.7, then (400, 500, 200)
    assert target.train is None
    target.add_train([500.0, 500.0, 500.0], frames=400, seconds=4.0)
    assert target.train == {"frames": 400, "seconds": 4.0}
    target.add_train([500.0] * 3, frames=500, seconds=5.0)
    assert target.train == {"frames": 400, "seconds": 4.0}  # the first reach is kept

    target.add_eval(None, 100, 1.0)
    target.add_eval(474.9, 200, 2.0)
    target.add_eval(475.0, 300, 3.0)
    target.add_eval(500.0, 400, 4.0)
    assert target.eval == {"frames": 300, "seconds": 3.0}

    restored = ReturnTarget(475.0, episodes=3)
    restored.load_state_dict(target.state_dict())
    assert restored.summary() == target.summary() and list(restored.recent) == list(target.recent)
    assert ReturnTarget(None).summary() == {"target": None, "train": None, "eval": None}


def test_finished_episode_returns_in_ending_order_with_open_episodes_carried():
    import torch

    from unified.metrics import episode_returns

    # env 0: an open episode (2 so far) ends at t=1, another ends at t=3; env 1 ends at t=1 and stays open
    rewards = torch.tensor([[1.0, 1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 0.0, 1.0]], dtype=torch.float64)
    dones = torch.tensor([[False, True, False, True, False], [False, True, False, False, False]])
    running = torch.tensor([2.0, 0.0], dtype=torch.float64)
    assert episode_returns(rewards, dones, running) == [4.0, 11.0, 5.0]  # by step, then env
    assert running.tolist() == [4.0, 8.0]
    assert episode_returns(rewards[:, :1], torch.zeros(2, 1, dtype=torch.bool), running) == []
    assert running.tolist() == [5.0, 13.0]


def test_eta_comes_from_whichever_budget_binds_first():
    from unified.loop.progress import eta_seconds

    # 1000 of 100k frames in 10 s: the frames alone would take 990 s more; a 60 s budget binds at 50 s left
    assert eta_seconds(1000, 10.0, 5, {"frames": 100_000, "seconds": 60.0, "episodes": None}) == 50.0
    assert eta_seconds(1000, 10.0, 5, {"frames": 100_000, "seconds": None, "episodes": None}) == 990.0
    assert (
        eta_seconds(1000, 10.0, 5, {"frames": 100_000, "seconds": None, "episodes": 10}) == 10.0
    )  # 5 more episodes at 0.5/s
    assert eta_seconds(1000, 70.0, 5, {"frames": 100_000, "seconds": 60.0, "episodes": None}) == 0.0
    assert math.isnan(eta_seconds(0, 0.0, 0, {"frames": 100}))


def test_short_runs_report_the_recent_episodes_return(tmp_path):
    """No 1000-step window closes in 1024 frames of 16 envs, yet the summary and the log lines show returns."""
    import io

    from unified.loop.progress import Progress

    summary = run_config(
        ["env=cartpole", "algo=ppo", "train.frames=1024", "eval.every=0", "progress=none"], tmp_path / "run"
    )
    assert summary["windows"] == 0 and summary["episodes"] > 0
    assert summary["recent_episode_return"] is not None and summary["recent_episode_return"] > 0
    stream = io.StringIO()
    progress = Progress(
        "log", 100_000, "ppo cartpole", stream=stream, budget={"frames": 100_000, "seconds": 60.0, "episodes": None}
    )
    progress.update(1000, 10.0, None, 21.5, 40)
    assert "recent episode return 21.5" in stream.getvalue() and "ETA 50s" in stream.getvalue()


def test_the_bar_shows_one_eta_and_it_counts_the_seconds_before_a_resume():
    """A resumed run's bar: tqdm's own elapsed/remaining (which restart at the resume) are not shown, ours is."""
    import io

    from unified.loop.progress import Progress

    stream = io.StringIO()
    progress = Progress("bar", 10_000, "ppo cartpole", stream=stream)
    progress.update(5_000, 100.0, 1.0, 2.0, 3)  # resumed at half the budget, 100 s trained before
    progress.close()
    line = stream.getvalue().replace("\r", "\n").strip().splitlines()[-1]
    assert "eta=100s" in line and line.count("eta") == 1 and "<" not in line, line
