"""The frame-stack buffer (unified/algorithms/frame_storage.py) stores each frame once and samples exactly what
today's buffer (TorchRL's LazyTensorStorage of whole stacks) samples when fed the same batches under the same RNG:
across episode ends, truncations, parallel envs, a ring that wraps, CatFrames' 'same' and 'constant' padding and
the random phase's several-batches-in-one layout."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import CatFrames, TransformedEnv

from unified.algorithms.base import replay_buffer_for
from unified.algorithms.frame_storage import FrameStackReplayBuffer, FrameStackStorage
from unified.envs import make_env

from conftest import compose_config

CPU = torch.device("cpu")


def assert_same_samples(old, new, seed: int, batch_size: int = 24) -> None:
    torch.manual_seed(seed)
    a = old.sample(batch_size)
    torch.manual_seed(seed)
    b = new.sample(batch_size)
    assert set(a.keys(True, True)) == set(b.keys(True, True))
    for key in a.keys(True, True):
        assert torch.equal(a[key], b[key]), key


def catch_batches(num_envs: int, steps: int, batches: int, padding: str = "same", max_steps: int = 6):
    """Batches [num_envs, steps] of random play on Catch, 3 frames stacked, episodes truncated after `max_steps`
    steps (and ending on their own)."""
    cfg = compose_config(["env=catch", f"env.num_envs={num_envs}", f"env.max_steps={max_steps}", "env.frame_stack=1"])
    env = make_env(cfg.env, num_envs, CPU, 3)
    env = TransformedEnv(env, CatFrames(N=3, dim=-3, in_keys=["observation"], padding=padding))
    collector = Collector(env, None, frames_per_batch=num_envs * steps, total_frames=num_envs * steps * batches)
    try:
        return [batch.clone() for batch in collector]
    finally:
        collector.shutdown()


@pytest.mark.parametrize("padding", ["same", "constant"])
def test_the_frame_buffer_samples_what_the_stacked_buffer_samples(padding):
    batches = catch_batches(num_envs=4, steps=8, batches=14, padding=padding)
    assert torch.stack([b["next", "truncated"] for b in batches]).sum() > 10  # many episode ends inside batches
    old = TensorDictReplayBuffer(storage=LazyTensorStorage(150), batch_size=24)
    new = replay_buffer_for(150, 24, CPU, frame_stack=3)
    assert isinstance(new.storage, FrameStackStorage)
    for i, batch in enumerate(batches):
        old.extend(batch.reshape(-1))
        new.extend(batch)
        assert len(old) == len(new) and old.writer._cursor == new.writer._cursor
        assert_same_samples(old, new, seed=i)
    assert old.writer._write_count > 150  # the ring wrapped several times
    # each row's newest frame once, plus about one frame per episode start
    assert new.storage.slots_used < 150 * 2
    every = torch.arange(len(old))
    assert torch.equal(old.storage.get(every)["observation"], new.storage.get(every)["observation"])


def test_several_batches_in_one_and_flat_rows_are_stored_exactly():
    """The random phase's [batches, num_envs, T] layout links each env across the batches; flat rows (no layout)
    are each their own stream, still exact."""
    batches = catch_batches(num_envs=3, steps=4, batches=9)
    old = TensorDictReplayBuffer(storage=LazyTensorStorage(100), batch_size=24)
    new = FrameStackReplayBuffer(storage=FrameStackStorage(100, 3), batch_size=24)
    flat = FrameStackReplayBuffer(storage=FrameStackStorage(100, 3), batch_size=24)
    for group in (batches[:3], batches[3:4], batches[4:]):
        together = torch.stack(group)  # [B, num_envs, T]
        old.extend(together.reshape(-1))
        new.extend(together)
        flat.extend(together.reshape(-1))
        assert_same_samples(old, new, seed=len(old))
        assert_same_samples(old, flat, seed=len(old))
    assert new.storage.slots_used < flat.storage.slots_used


def test_frames_are_shared_only_where_they_are_equal():
    """A stream whose next observation does not continue its observation (no CatFrames) still comes back whole."""
    k, n = 4, 2
    obs = torch.randint(0, 255, (n, 5, k, 6, 6), dtype=torch.uint8)
    nxt = torch.randint(0, 255, (n, 5, k, 6, 6), dtype=torch.uint8)
    td = TensorDict({"observation": obs, "next": {"observation": nxt}, "x": torch.arange(10).view(n, 5)}, [n, 5])
    buffer = FrameStackReplayBuffer(storage=FrameStackStorage(10, k), batch_size=4)
    buffer.extend(td)
    rows = buffer.storage.get(torch.arange(10))
    assert torch.equal(rows["observation"], obs.reshape(10, k, 6, 6))
    assert torch.equal(rows["next", "observation"], nxt.reshape(10, k, 6, 6))
    assert buffer.storage.slots_used == 10 * 2 * k


def test_a_pixel_buffer_of_a_million_transitions_fits_in_8_gb():
    """Atari's 84x84 frames stacked 4 deep: the pool holds a frame per transition and a sixteenth more; the
    other fields and slot tables are a few tens of bytes per row (computed from the storage's sizes, not filled)."""
    storage = FrameStackStorage(1_000_000, 4)
    storage._init_pool((1, 84, 84), torch.uint8, streams=8)
    pool = storage.nbytes()
    other_fields = 8 + 6 * 4 + 4 + 4 + 6 + 8  # action, action values, chosen value, reward, done flags, index
    assert pool + other_fields * 1_000_000 < 8e9
