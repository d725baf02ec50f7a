"""Checkpoint formats: meta.json names its format; a checkpoint of format 1 (tests/fixtures/checkpoint_v1, made by
scripts/make_checkpoint_fixture.py before formats were named) still resumes, and its next checkpoint is format 2;
a newer format is refused in one line that says to upgrade unified."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from unified.common.errors import UserError
from unified.config.schemas import compose_config
from unified.loop import checkpoint as ckpt
from unified.loop.experiment import Experiment
from unified.loop.launch import run_experiment
from unified.loop.state import rng_states, set_rng_states

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures"
FIXTURE = FIXTURES / "checkpoint_v1"
FIXTURE_CKPT = "ckpt_000000000256"


@pytest.fixture
def old_run(tmp_path) -> Path:
    """A copy of the format-1 run (the fixture itself is never written to)."""
    run_dir = tmp_path / "run"
    shutil.copytree(FIXTURE, run_dir)
    return run_dir


def resume(run_dir: Path, *extra: str) -> dict:
    """resume=true as the fixture was made (with the defaults of its config.yaml, not the suite's switches)."""
    overrides = ["resume=true", *extra]
    return run_experiment(compose_config(overrides), run_dir, overrides=overrides)


def test_the_fixture_is_format_1():
    meta = json.loads((FIXTURE / "checkpoints" / FIXTURE_CKPT / "meta.json").read_text())
    info = json.loads((FIXTURE / "checkpoints" / FIXTURE_CKPT / "buffers" / "replay" / "buffer.json").read_text())
    assert "format" not in meta and "format_version" not in meta and info["version"] == 1
    assert sum(p.stat().st_size for p in FIXTURE.rglob("*") if p.is_file()) < 200_000


def test_a_format_1_buffer_is_read_row_for_row(old_run):
    from unified.config.run_folder import load_run_config

    experiment = Experiment(load_run_config(old_run), old_run / "other")
    folder = old_run / "checkpoints" / FIXTURE_CKPT
    ckpt.load_replay_buffer(folder, {"replay": experiment.replay_buffer})
    info = json.loads((folder / "buffers" / "replay" / "buffer.json").read_text())
    rows = experiment.replay_buffer.storage.get(torch.arange(info["length"]))
    for i, field in enumerate(info["fields"]):
        raw = np.fromfile(folder / "buffers" / "replay" / f"{i}.bin", dtype=np.uint8)
        want = torch.from_numpy(raw).view(getattr(torch, field["dtype"])).reshape(field["shape"])
        assert torch.equal(rows[tuple(field["key"])], want), field["key"]
    assert experiment.replay_buffer.writer.state_dict() == {"_cursor": info["cursor"], "_write_count": 256}


def test_a_format_1_run_resumes_and_continues_in_format_2(old_run):
    rng = rng_states()
    try:
        summary = resume(old_run, "train.frames=384")
        assert summary["frames"] == 384
        newest = ckpt.find_checkpoint(old_run)
        meta = json.loads((newest / "meta.json").read_text())
        assert (meta["format"], meta["format_version"]) == ("unified-checkpoint", 2)
        assert json.loads((newest / "buffers" / "replay" / "buffer.json").read_text())["version"] == 2
        assert resume(old_run, "train.frames=448")["frames"] == 448  # and format 2 resumes in turn
    finally:
        set_rng_states(rng)


def test_a_newer_checkpoint_format_is_refused_in_one_line(old_run):
    meta_path = old_run / "checkpoints" / FIXTURE_CKPT / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta_path.write_text(json.dumps({**meta, "format": "unified-checkpoint", "format_version": 3}))
    with pytest.raises(UserError) as err:
        resume(old_run, "train.frames=384")
    message = str(err.value)
    assert "\n" not in message and "format version 3" in message and "upgrade unified" in message
    meta_path.write_text(json.dumps({**meta, "format": "something-else", "format_version": 2}))
    with pytest.raises(UserError, match="not a unified checkpoint"):
        resume(old_run, "train.frames=384")


def test_a_newer_buffer_format_is_refused_in_one_line(old_run):
    info_path = old_run / "checkpoints" / FIXTURE_CKPT / "buffers" / "replay" / "buffer.json"
    info_path.write_text(json.dumps({**json.loads(info_path.read_text()), "version": 3}))
    with pytest.raises(UserError) as err:
        resume(old_run, "train.frames=384")
    assert "\n" not in str(err.value) and "version 3" in str(err.value) and "upgrade unified" in str(err.value)


@pytest.mark.parametrize("fixture", sorted(p.name for p in FIXTURES.glob("checkpoint_v*")))
def test_every_committed_format_resumes_into_the_current_one(tmp_path, fixture):
    """Each format a release wrote (scripts/make_checkpoint_fixture.py commits one per format) resumes today."""
    run_dir = tmp_path / "run"
    shutil.copytree(FIXTURES / fixture, run_dir)
    rng = rng_states()
    try:
        assert resume(run_dir, "train.frames=320")["frames"] == 320
    finally:
        set_rng_states(rng)
    meta = json.loads((ckpt.find_checkpoint(run_dir) / "meta.json").read_text())
    assert meta["format_version"] == ckpt.CHECKPOINT_FORMAT["format_version"]
    assert sum(p.stat().st_size for p in (FIXTURES / fixture).rglob("*") if p.is_file()) < 200_000
