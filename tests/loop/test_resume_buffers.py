"""The kill tests (tests/loop/test_resume.py) on the buffer format 2: a pixel DQN run with stacked frames (its buffer a
FrameStackStorage) killed after checkpoints that hard-link their unchanged chunks from the one before, or inside
such a write, resumes exactly; and so does a vector SAC run whose buffer wraps between its checkpoints, and runs with
hindsight relabelling (algo.her=true: DQN on bitflip, SAC on FetchReach), whose goals are drawn at sample time."""

from __future__ import annotations

import pytest
from test_resume import BASE, assert_same, kill_at_update, kill_in_checkpoint_write, killed_and_resumed

from unified.algorithms.frame_storage import FrameStackStorage
from unified.algorithms.her import StreamHERReplayBuffer
from unified.loop.experiment import Experiment

from conftest import outputs, run_config

PIXEL_DQN = [
    *BASE,
    "algo=dqn",
    "env=catch",
    "env.frame_stack=3",
    "network=cnn",
    "algo.learning_starts=128",
    "algo.buffer_size=2000",
    "algo.batch_size=16",
]
# 300 transitions: the ring wraps between every two checkpoints (every 256 frames)
SAC_WRAPPING = [
    *BASE,
    "algo=sac",
    "env=pendulum",
    "algo.learning_starts=128",
    "algo.batch_size=32",
    "algo.buffer_size=300",
]

KILLS = {
    "after_two_linked_checkpoints": lambda m, algo: kill_at_update(m, algo, 11),  # resumes from the one at 512
    "in_a_linking_write": lambda m, algo: kill_in_checkpoint_write(m, 3),
}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    cache = {}

    def run(overrides: tuple[str, ...]) -> dict:
        if overrides not in cache:
            run_dir = tmp_path_factory.mktemp("full") / "run"
            run_config(list(overrides), run_dir)
            cache[overrides] = outputs(run_dir)
        return cache[overrides]

    return run


@pytest.mark.parametrize("kill", list(KILLS))
def test_a_pixel_dqn_run_with_stacked_frames_resumes_exactly(tmp_path, monkeypatch, uninterrupted, kill):
    storages = []
    init = Experiment.__init__

    def recording(self, *args, **kwargs):
        init(self, *args, **kwargs)
        storages.append(self.replay_buffer.storage)

    monkeypatch.setattr(Experiment, "__init__", recording)
    resumed = killed_and_resumed(tmp_path, monkeypatch, PIXEL_DQN, lambda m: KILLS[kill](m, "dqn"))
    assert storages and all(isinstance(s, FrameStackStorage) for s in storages)
    linked = [p for p in (resumed / "checkpoints").rglob("frames.*.bin") if p.stat().st_nlink > 1]
    assert linked, "no frame chunk was linked between checkpoints"
    assert_same(outputs(resumed), uninterrupted(tuple(PIXEL_DQN)))


def test_a_sac_run_whose_buffer_wraps_between_checkpoints_resumes_exactly(tmp_path, monkeypatch, uninterrupted):
    resumed = killed_and_resumed(tmp_path, monkeypatch, SAC_WRAPPING, lambda m: KILLS["in_a_linking_write"](m, "sac"))
    assert_same(outputs(resumed), uninterrupted(tuple(SAC_WRAPPING)))


# algo.her=true: the buffer wraps between checkpoints (DQN), SAC on a MuJoCo goal task; the random phase of the last
# one is collected in large batches ([batches, N, T] extends)
HER_RUNS = {
    "dqn_bitflip": [
        *BASE,
        "algo=dqn",
        "env=bitflip",
        "algo.her=true",
        "algo.learning_starts=128",
        "algo.batch_size=32",
        "algo.buffer_size=300",
    ],
    "sac_fetchreach": [
        *BASE,
        "algo=sac",
        "env=robotics",
        "env.id=FetchReach-v4",
        "algo.her=true",
        "algo.learning_starts=128",
        "algo.batch_size=32",
    ],
    "dqn_bitflip_random_phase": [
        *(o for o in BASE if not o.startswith("algo.steps_per_batch")),
        "train.frames=768",
        "algo=dqn",
        "env=bitflip",
        "algo.her=true",
        "algo.steps_per_batch=1",
        "algo.learning_starts=600",
        "algo.batch_size=32",
    ],
}


@pytest.mark.parametrize(
    "name,kill",
    [
        ("dqn_bitflip", "after_two_linked_checkpoints"),
        ("dqn_bitflip", "in_a_linking_write"),
        ("sac_fetchreach", "in_a_linking_write"),
        ("dqn_bitflip_random_phase", "after_two_linked_checkpoints"),
    ],
)
def test_a_her_run_resumes_exactly(tmp_path, monkeypatch, uninterrupted, name, kill):
    buffers = []
    init = Experiment.__init__

    def recording(self, *args, **kwargs):
        init(self, *args, **kwargs)
        buffers.append(self.replay_buffer)

    monkeypatch.setattr(Experiment, "__init__", recording)
    algo = next(o for o in HER_RUNS[name] if o.startswith("algo=")).split("=")[1]
    resumed = killed_and_resumed(tmp_path, monkeypatch, HER_RUNS[name], lambda m: KILLS[kill](m, algo))
    assert buffers and all(isinstance(b, StreamHERReplayBuffer) for b in buffers)
    assert_same(outputs(resumed), uninterrupted(tuple(HER_RUNS[name])))
