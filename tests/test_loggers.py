"""The Rerun logger's recording, read back with rerun's own reader."""

from __future__ import annotations

import csv
from collections import Counter

from rerun.chunk import RrdReader

from conftest import TINY, run_config


def test_rerun_recording_holds_the_learning_curves_on_both_timelines(tmp_path):
    run_config(["logger=rerun", *TINY], tmp_path / "run")
    reader = RrdReader(tmp_path / "run" / "recording.rrd")
    assert [r.recording_id for r in reader.recordings()] == ["run"]  # one recording, named after the run folder
    assert len(reader.blueprints()) == 1  # opens on the curves
    rows, timelines = Counter(), {}
    for chunk in reader.stream().collect().stream():
        rows[str(chunk.entity_path)] += chunk.num_rows
        timelines[str(chunk.entity_path)] = set(chunk.timeline_names)
    with open(tmp_path / "run" / "metrics.csv") as fh:
        windows = len(list(csv.DictReader(fh)))
    with open(tmp_path / "run" / "eval.csv") as fh:
        evaluations = len(list(csv.DictReader(fh)))
    assert windows > 0 and rows["/reward/train"] == windows
    assert evaluations > 0 and rows["/reward/eval"] == evaluations
    assert rows["/train/loss_objective"] > 0 and rows["/train/fps"] > 0
    for entity in ("/reward/train", "/reward/eval", "/train/fps"):
        assert {"frames", "train_time"} <= timelines[entity], timelines[entity]


def test_updates_csv_gains_the_loss_columns_once_an_off_policy_learner_starts(tmp_path):
    run_config(["algo=dqn", "env=cartpole", "algo.learning_starts=256", "env.num_envs=4", *TINY], tmp_path / "run")
    with open(tmp_path / "run" / "updates.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert "loss_q" in rows[0] and "epsilon" in rows[0]
    assert rows[0]["loss_q"] == "" and rows[-1]["loss_q"] != ""  # before learning: empty; after: logged
