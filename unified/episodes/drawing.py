"""Replays into Rerun: an episode on the `step` timeline (`draw_episode`), what never moves
(`log_static`), and the views and blueprint to watch it (`replay_views`, `replay_blueprint`)."""

from __future__ import annotations

from typing import Any, Optional

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from unified.episodes.replayer import Episode, Layout

ROOT = "replay"  # every replay entity lives under /replay (also inside a training recording)
GOAL_COLORS = {"desired_goal": (230, 40, 40), "achieved_goal": (40, 200, 60)}  # in the scene: target red, reached green
GOAL_RADIUS = 0.03  # metres: about a Fetch target's size


def observation_image(observation: np.ndarray, frame_stack: int) -> np.ndarray:
    """[C, H, W] (frame_stack frames of C / frame_stack channels each) -> one image, the frames side
    by side, oldest on the left, a grey column between them."""
    c = observation.shape[0]
    per = c // frame_stack if frame_stack > 0 and c % frame_stack == 0 else c
    if per not in (1, 3):
        per = 1  # channels that are not grey or RGB frames: each channel on its own
    frames = [observation[i : i + per].transpose(1, 2, 0) for i in range(0, c, per)]
    if len(frames) > 1:
        gap = np.full(
            (frames[0].shape[0], 2, per), 128 if observation.dtype == np.uint8 else 0.5, dtype=observation.dtype
        )
        frames = [part for f in frames for part in (f, gap)][:-1]
    image = np.concatenate(frames, axis=1)
    return image[..., 0] if per == 1 else image


def log_static(rec: rr.RecordingStream, layout: Layout) -> None:
    """What never changes: series names, and the scene's fixed geometry."""
    rec.log(f"{ROOT}/action", rr.SeriesLines(names=["action"] if layout.discrete else layout.action_names), static=True)
    rec.log(f"{ROOT}/reward", rr.SeriesLines(names=["reward"]), static=True)
    rec.log(f"{ROOT}/return", rr.SeriesLines(names=["return so far"]), static=True)
    if layout.value_label:
        rec.log(f"{ROOT}/value", rr.SeriesLines(names=[layout.value_label]), static=True)
    if not layout.image_observation:
        rec.log(f"{ROOT}/observation/values", rr.SeriesLines(names=layout.observation_names), static=True)
    for key, size in zip(layout.goal_keys, layout.goal_sizes):
        rec.log(f"{ROOT}/goal/{key}", rr.SeriesLines(names=[f"{key}[{i}]" for i in range(size)]), static=True)
    if layout.goal_keys:
        rec.log(f"{ROOT}/success", rr.SeriesLines(names=["is_success"]), static=True)
    if layout.scene is not None:
        layout.scene.log_static(rec, f"{ROOT}/scene")


def draw_episode(
    rec: rr.RecordingStream, episode: Episode, first_step: int = 0, times: Optional[dict[str, float]] = None
) -> int:
    """Logs `episode` on the `step` timeline from `first_step` on (its T actions at first_step ..
    first_step + T - 1, the state it ended in at first_step + T) and on `episode` (its index);
    `times` adds fixed points on other timelines (training: frames, train_time). Returns the next
    free step. The recording's time context is cleared afterwards."""
    layout, fixed = episode.layout, dict(times or {})

    def at(step: int) -> None:
        rec.set_time("step", sequence=step)
        rec.set_time("episode", sequence=episode.index)
        for name, value in fixed.items():
            if name == "train_time":
                rec.set_time(name, duration=float(value))
            else:
                rec.set_time(name, sequence=int(value))

    def state(observation: np.ndarray, snapshot: Any, goals: dict) -> None:
        for key, goal in goals.items():  # a goal env's goals: series, and points in the 3-D scene
            rec.log(f"{ROOT}/goal/{key}", rr.Scalars(goal.astype(np.float64)))
            if layout.scene is not None and goal.size in (2, 3):
                position = np.pad(goal.astype(np.float32), (0, 3 - goal.size))  # a maze's x, y on its floor
                rec.log(
                    f"{ROOT}/scene/{key}",
                    rr.Points3D([position], radii=GOAL_RADIUS, colors=[GOAL_COLORS.get(key, (255, 255, 255))]),
                )
        if layout.image_observation:
            rec.log(f"{ROOT}/observation/image", rr.Image(observation_image(observation, layout.frame_stack)))
        else:
            flat = observation.reshape(-1).astype(np.float64)
            rec.log(f"{ROOT}/observation/bars", rr.BarChart(flat))
            rec.log(f"{ROOT}/observation/values", rr.Scalars(flat))
        if snapshot is not None:
            layout.scene.draw(rec, f"{ROOT}/scene", snapshot)

    where = "".join(f", {k}={v:.1f}" if k == "train_time" else f", {k}={int(v)}" for k, v in fixed.items())
    at(first_step)
    start = f"env seeded with {episode.seed}" if episode.seed is not None else "where the previous one left the env"
    rec.log(
        f"{ROOT}/events", rr.TextLog(f"episode {episode.index} starts ({start}{where})", level=rr.TextLogLevel.INFO)
    )
    running = 0.0
    for t, step in enumerate(episode.steps):
        at(first_step + t)
        state(step.observation, step.scene, step.goals)
        if step.success is not None:
            rec.log(f"{ROOT}/success", rr.Scalars(float(step.success)))
        action = np.asarray(step.action, dtype=np.float64).reshape(-1)
        rec.log(f"{ROOT}/action", rr.Scalars(action))
        running += step.reward
        rec.log(f"{ROOT}/reward", rr.Scalars(step.reward))
        rec.log(f"{ROOT}/return", rr.Scalars(running))
        if step.value is not None:
            rec.log(f"{ROOT}/value", rr.Scalars(step.value))
        if step.q_values is not None:
            rec.log(f"{ROOT}/q_values", rr.BarChart(step.q_values))
        if step.action_probs is not None:
            rec.log(f"{ROOT}/policy", rr.BarChart(step.action_probs))
    end = first_step + len(episode.steps)
    at(end)
    state(episode.final_observation, episode.final_scene, episode.final_goals)
    level = rr.TextLogLevel.WARN if episode.end.startswith("cut") else rr.TextLogLevel.INFO
    rec.log(
        f"{ROOT}/events",
        rr.TextLog(
            f"episode {episode.index} ends ({episode.end}) after {len(episode.steps)} steps: "
            f"return {episode.episode_return:.3f}",
            level=level,
        ),
    )
    rec.reset_time()
    return end + 1


def replay_views(layout: Layout) -> rrb.Container:
    """The views of a replay: scene and observation on the left, the numbers on the right."""
    left = []
    if layout.scene is not None:
        left.append(layout.scene.view(f"/{ROOT}/scene"))
    if layout.image_observation:
        frames = " (stacked frames, oldest left)" if layout.frame_stack > 1 else ""
        left.append(rrb.Spatial2DView(origin=f"/{ROOT}/observation", name=f"Observation{frames}"))
    else:
        left.append(
            rrb.Vertical(
                rrb.BarChartView(origin=f"/{ROOT}/observation/bars", name="Observation"),
                rrb.TimeSeriesView(origin=f"/{ROOT}/observation/values", name="Observation over time"),
            )
        )
    right = [
        rrb.TimeSeriesView(origin=f"/{ROOT}/return", name="Return so far"),
        rrb.TimeSeriesView(origin=f"/{ROOT}/reward", name="Reward"),
    ]
    if layout.value_label:
        right.append(rrb.TimeSeriesView(origin=f"/{ROOT}/value", name=f"Value estimate: {layout.value_label}"))
    if layout.goal_keys:
        right.append(rrb.TimeSeriesView(origin=f"/{ROOT}/goal", name="Goals (desired, achieved)"))
        right.append(rrb.TimeSeriesView(origin=f"/{ROOT}/success", name="Success (is_success)"))
    action = (
        "Action (" + ", ".join(f"{i} {n}" for i, n in enumerate(layout.action_names)) + ")"
        if layout.discrete
        else "Action"
    )
    right.append(rrb.TimeSeriesView(origin=f"/{ROOT}/action", name=action))
    if layout.q_values:
        right.append(rrb.BarChartView(origin=f"/{ROOT}/q_values", name="Q(s, a) per action"))
    if layout.action_probs:
        right.append(rrb.BarChartView(origin=f"/{ROOT}/policy", name="Policy: action probabilities"))
    right.append(rrb.TextLogView(origin=f"/{ROOT}/events", name="Episodes"))
    return rrb.Horizontal(rrb.Vertical(*left), rrb.Vertical(*right), column_shares=[3, 2], name="Replay")


def replay_blueprint(layout: Layout) -> rrb.Blueprint:
    return rrb.Blueprint(
        replay_views(layout),
        rrb.TimePanel(timeline="step", fps=layout.fps, play_state="playing", loop_mode="all"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )
