"""Replay buffers in checkpoints, format 2 (unified/loop/buffer_store.py): a checkpoint writes the chunks holding rows
written since the run's previous one and hard-links the rest; a wrap rewrites only the overwritten chunks; the
restored buffer is exact; every damaged, missing or out-of-place chunk is one line."""

from __future__ import annotations

import errno
import json
import os
import shutil

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from unified.algorithms.frame_storage import FrameStackReplayBuffer, FrameStackStorage
from unified.common.errors import UserError
from unified.loop import buffer_store
from unified.loop import checkpoint as ckpt


@pytest.fixture
def small_chunks(monkeypatch):
    """Chunks of a few KB, so a small buffer has many."""
    monkeypatch.setattr(buffer_store, "CHUNK_BYTES", 1024)


def rows(start: int, count: int) -> TensorDict:
    i = torch.arange(start, start + count)
    return TensorDict(
        {
            "observation": i[:, None].float().expand(count, 4).clone(),
            "done": (i % 7 == 0)[:, None],
            "next": {"observation": i[:, None].float().expand(count, 4) + 1, "reward": i[:, None].float()},
        },
        [count],
    )


def vector_buffer(capacity: int = 1000) -> TensorDictReplayBuffer:
    return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), batch_size=8)


def buffer_files(ckpt_dir):
    return {p.name: p.stat() for p in (ckpt_dir / "buffers" / "replay").iterdir()}


def save(run_dir, frames, buffer, keep=3):
    return ckpt.save_checkpoint(run_dir, frames, {}, {"frames": frames}, {"replay": buffer}, keep=keep)


def restored(ckpt_dir, like):
    fresh = like()
    ckpt.load_replay_buffer(ckpt_dir, {"replay": fresh})
    return fresh


def assert_same_buffer(a, b) -> None:
    assert len(a) == len(b) and a.writer.state_dict() == b.writer.state_dict()
    every = torch.arange(len(a))
    x, y = a.storage.get(every), b.storage.get(every)
    for key in x.keys(True, True):
        assert torch.equal(x[key], y[key]), key


def test_a_checkpoint_writes_only_the_chunks_changed_since_the_previous_one(tmp_path, small_chunks):
    buffer = vector_buffer()
    buffer.extend(rows(0, 600))
    first = save(tmp_path, 600, buffer)
    buffer.extend(rows(600, 40))  # rows 600..639: one or two chunks of each field
    second = save(tmp_path, 640, buffer)
    before, after = buffer_files(first), buffer_files(second)
    linked = [name for name in after if name in before and after[name].st_ino == before[name].st_ino]
    written = [name for name in after if name not in linked and name.endswith(".bin")]
    assert linked and written
    assert sum(after[n].st_size for n in written) < 0.25 * sum(s.st_size for n, s in after.items() if n.endswith("bin"))
    assert all(after[n].st_nlink == 2 for n in linked)
    assert_same_buffer(restored(second, vector_buffer), buffer)
    assert_same_buffer(restored(first, vector_buffer), restored(first, vector_buffer))


def test_a_wrap_rewrites_only_the_overwritten_chunks_and_pruning_keeps_checkpoints_whole(tmp_path, small_chunks):
    buffer = vector_buffer(500)
    buffer.extend(rows(0, 500))
    save(tmp_path, 500, buffer, keep=1)
    buffer.extend(rows(500, 10))  # overwrites rows 0..9, inside the first chunk
    second = save(tmp_path, 510, buffer, keep=1)  # the first checkpoint is pruned: links keep the chunks
    assert sorted(p.name for p in (tmp_path / "checkpoints").glob("ckpt_*")) == [second.name]
    info = json.loads((second / "buffers" / "replay" / "buffer.json").read_text())
    for array in info["arrays"]:
        generations = [int(f.split(".")[2]) for f in array["files"]]
        assert generations[0] == 510 and len(generations) > 1 and all(g == 500 for g in generations[1:]), array["name"]
    assert_same_buffer(restored(second, lambda: vector_buffer(500)), buffer)


def test_a_restored_buffer_continues_exactly_and_links_from_the_checkpoint_it_came_from(tmp_path, small_chunks):
    buffer = vector_buffer()
    buffer.extend(rows(0, 300))
    first = save(tmp_path / "a", 300, buffer)
    resumed = restored(first, vector_buffer)
    for b in (buffer, resumed):
        b.extend(rows(300, 20))
    torch.manual_seed(0)
    want = buffer.sample(16)
    torch.manual_seed(0)
    got = resumed.sample(16)
    assert all(torch.equal(want[k], got[k]) for k in want.keys(True, True))
    second = save(tmp_path / "a", 320, resumed)
    shared = buffer_files(first).keys() & buffer_files(second).keys()
    assert any(n.endswith(".bin") for n in shared)


def test_a_buffer_restored_from_another_run_never_links_to_its_files(tmp_path, small_chunks):
    buffer = vector_buffer()
    buffer.extend(rows(0, 300))
    theirs = save(tmp_path / "theirs", 300, buffer)
    resumed = restored(theirs, vector_buffer)
    resumed.extend(rows(300, 20))
    ours = save(tmp_path / "ours", 320, resumed)
    inodes = {s.st_ino for s in buffer_files(theirs).values()}
    assert all(s.st_nlink == 1 and s.st_ino not in inodes for s in buffer_files(ours).values())


def test_links_that_fail_are_copies(tmp_path, small_chunks, monkeypatch):
    buffer = vector_buffer()
    buffer.extend(rows(0, 300))
    save(tmp_path, 300, buffer)
    buffer.extend(rows(300, 5))

    def no_links(source, target):
        raise OSError(errno.EXDEV, "cross-device link")

    monkeypatch.setattr(os, "link", no_links)
    second = save(tmp_path, 305, buffer)
    assert all(s.st_nlink == 1 for s in buffer_files(second).values())
    assert_same_buffer(restored(second, vector_buffer), buffer)


def frame_batch(stream: torch.Tensor, steps: int, generator) -> tuple[TensorDict, torch.Tensor]:
    """[num_envs, steps] rows of 2-deep stacks of 5x5 frames that continue `stream` [num_envs, 2, 5, 5]."""
    obs, nxt = [], []
    for _ in range(steps):
        new = torch.randint(0, 255, (stream.shape[0], 1, 5, 5), dtype=torch.uint8, generator=generator)
        after = torch.cat([stream[:, 1:], new], 1)
        obs.append(stream)
        nxt.append(after)
        stream = after
    n = stream.shape[0]
    td = TensorDict(
        {"observation": torch.stack(obs, 1), "next": {"observation": torch.stack(nxt, 1)}, "a": torch.ones(n, steps)},
        [n, steps],
    )
    return td, stream


def frame_buffer():
    return FrameStackReplayBuffer(storage=FrameStackStorage(120, 2), batch_size=8)


def test_a_frame_stack_buffer_round_trips_and_writes_only_new_frames(tmp_path, small_chunks):
    g = torch.Generator().manual_seed(0)
    buffer, stream = frame_buffer(), torch.zeros(3, 2, 5, 5, dtype=torch.uint8)
    for _ in range(5):
        batch, stream = frame_batch(stream, 6, g)
        buffer.extend(batch)
    first = save(tmp_path, 90, buffer)
    batch, stream = frame_batch(stream, 2, g)
    buffer.extend(batch)
    second = save(tmp_path, 96, buffer)
    before, after = buffer_files(first), buffer_files(second)
    frames = [n for n in after if n.startswith("frames.")]
    assert any(n in before and after[n].st_ino == before[n].st_ino for n in frames)
    copy = restored(second, frame_buffer)
    assert_same_buffer(copy, buffer)
    batch, stream = frame_batch(stream, 4, g)  # both go on: the streams' open stacks were restored too
    buffer.extend(batch.clone())
    copy.extend(batch.clone())
    assert_same_buffer(copy, buffer)
    assert copy.storage.slots_used == buffer.storage.slots_used


# ---------------------------------------------------------------------------- damage: one line each
def damaged(tmp_path, how, frame=False):
    if frame:
        g = torch.Generator().manual_seed(0)
        buffer = frame_buffer()
        buffer.extend(frame_batch(torch.zeros(3, 2, 5, 5, dtype=torch.uint8), 6, g)[0])
        make = frame_buffer
    else:
        buffer, make = vector_buffer(), vector_buffer
        buffer.extend(rows(0, 300))
    folder = save(tmp_path, 1, buffer) / "buffers" / "replay"
    info = json.loads((folder / "buffer.json").read_text())
    how(folder, info)
    with pytest.raises(UserError) as err:
        ckpt.load_replay_buffer(folder.parent.parent, {"replay": make()})
    assert "\n" not in str(err.value) and "buffers/replay" in str(err.value)
    return str(err.value)


def chunk(folder, info, array="field0", index=0):
    entry = next(a for a in info["arrays"] if a["name"] == array)
    return folder / entry["files"][index]


def rewrite(folder, info):
    (folder / "buffer.json").write_text(json.dumps(info))


DAMAGE = {
    "missing": (lambda f, i: chunk(f, i).unlink(), "missing"),
    "truncated": (lambda f, i: chunk(f, i).write_bytes(chunk(f, i).read_bytes()[:-1]), "truncated"),
    "padded": (lambda f, i: chunk(f, i).write_bytes(chunk(f, i).read_bytes() + b"\0"), "truncated or damaged"),
    "a bool that is not": (
        lambda f, i: (lambda p: p.write_bytes(b"\x07" * p.stat().st_size))(
            chunk(f, i, next(a["name"] for a in i["arrays"] if a["dtype"] == "bool"))
        ),
        "true/false",
    ),
    "a path for a chunk": (
        lambda f, i: (i["arrays"][0]["files"].__setitem__(0, "../../state.pt"), rewrite(f, i)),
        "not field0.0",
    ),
    "a symlink for a chunk": (
        lambda f, i: (lambda p: (p.unlink(), p.symlink_to(f.parent.parent / "state.pt")))(chunk(f, i)),
        "missing",
    ),
    "a chunk too few": (lambda f, i: (i["arrays"][0]["files"].pop(), rewrite(f, i)), "array 0"),
    "a cursor past the length": (lambda f, i: (i.update(cursor=299), rewrite(f, i)), "cannot be a buffer"),
}


@pytest.mark.parametrize("name", list(DAMAGE))
def test_a_damaged_chunk_is_one_line(tmp_path, small_chunks, name):
    how, says = DAMAGE[name]
    assert says in damaged(tmp_path, how)


def test_a_frame_pool_naming_slots_outside_it_is_one_line(tmp_path, small_chunks):
    def out_of_pool(folder, info):
        path = chunk(folder, info, "frame_refs")
        refs = torch.frombuffer(bytearray(path.read_bytes()), dtype=torch.long).clone()
        refs[3] = 10**6
        path.unlink()  # a new file in its place: the linked one (the same inode elsewhere) stays as it was
        path.write_bytes(refs.numpy().tobytes())

    assert "outside the pool" in damaged(tmp_path, out_of_pool, frame=True)


def test_reading_a_checkpoint_changes_nothing_in_it(tmp_path, small_chunks):
    buffer = vector_buffer()
    buffer.extend(rows(0, 300))
    folder = save(tmp_path, 1, buffer)
    stats = {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*")}
    restored(folder, vector_buffer).extend(rows(300, 10))
    assert {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*")} == stats
    shutil.rmtree(folder)


def test_a_her_buffer_round_trips_and_samples_the_same_relabelled_goals(tmp_path, small_chunks):
    """algo.her=true's buffer (unified/algorithms/her.py) is saved as any other: restored mid-wrap, the next extend
    and samples (goals drawn per env copy) are the uninterrupted buffer's."""
    from algorithms.test_her import goal_reward, rollout

    from unified.algorithms.her import StreamHERReplayBuffer, her_replay_buffer

    def her_buffer():
        return her_replay_buffer(50, 32, "cpu", goal_reward, her_k=4, strategy="future")

    buffer = her_buffer()
    batches = rollout(9)
    for batch in batches[:7]:
        buffer.extend(batch)
    resumed = restored(save(tmp_path / "a", 84, buffer), her_buffer)
    assert isinstance(resumed, StreamHERReplayBuffer)
    assert_same_buffer(buffer, resumed)
    for batch in batches[7:]:
        buffer.extend(batch)
        resumed.extend(batch)
    for _ in range(3):
        torch.manual_seed(1)
        want = buffer.sample()
        torch.manual_seed(1)
        got = resumed.sample()
        assert (want["desired_goal"][:, 0] >= 0).any()
        assert all(torch.equal(want[k], got[k]) for k in want.keys(True, True))
