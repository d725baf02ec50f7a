"""A replay buffer for stacked image observations that stores each frame once.

The envs stack frames with TorchRL's CatFrames (unified/envs/base.py), so every transition arrives with an
`observation` of k frames and a ("next", "observation") of k frames, k - 1 of them shared with the observation and
k - 1 of the observation shared with the stream's previous transition. `FrameStackStorage` keeps one pool of single
frames and, per row, the k + k pool slots its two stacks are made of; `get` rebuilds both stacks from the pool, so
a sample holds exactly the values that were extended (whatever CatFrames' padding at an episode's start was).

A frame is shared only where the values say so: a row's observation reuses its stream's last next-observation
slots when the frames are equal, its next observation reuses its own observation's slots when they are equal, and
any other frame gets a slot of its own. Streams are the envs of the [.., num_envs, T] batches
`FrameStackReplayBuffer.extend` takes (their rows are not contiguous across batches); flat rows are each their
own stream. A slot is counted by the rows and stream ends that name it and freed when none does, so overwriting a
row never loses a frame a newer row still needs.

Hand-written: TorchRL's way (CatFrames as a buffer transform over a SliceSampler) samples slices, not the uniform
transitions of the buffer it would replace, and rebuilds stacks at episode starts with its own padding.
"""

from __future__ import annotations

from typing import Optional

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

OBSERVATION, NEXT_OBSERVATION = "observation", ("next", "observation")
SPARE_SLOTS = 16  # slots beyond the capacity, as a share of it (1/16): episode starts and the streams' open stacks


class FrameStackStorage(LazyTensorStorage):
    """A LazyTensorStorage whose rows keep every field but the two observations, which live in a pool of frames.

    frames [slots, c, H, W]: the pool; refs [capacity, 2k] int64: row -> slots of its observation (first k) and of
    its next observation (last k); refcount [slots]: rows and stream ends naming each slot; slot_written [slots]:
    the value of `frames_written` when each slot was last written (checkpoints write only changed chunks);
    windows [num_streams, k]: each stream's last next observation (-1: none yet)."""

    def __init__(self, max_size: int, frame_stack: int, *, device="cpu"):
        super().__init__(max_size, device=device)
        if frame_stack < 2:
            raise ValueError(f"FrameStackStorage stores stacks of 2 or more frames, not {frame_stack}")
        self.frame_stack = frame_stack
        self.frames: Optional[torch.Tensor] = None
        self.refs: Optional[torch.Tensor] = None
        self.refcount: Optional[torch.Tensor] = None
        self.slot_written: Optional[torch.Tensor] = None
        self.windows: Optional[torch.Tensor] = None
        self.slots_used = 0  # slots ever handed out: the pool's high-water mark (all of them are in frames[:this])
        self.frames_written = 0  # frames written into the pool so far
        self._free = torch.empty(0, dtype=torch.long)  # slots with no reference, below slots_used
        self.pending_layout: Optional[tuple[int, int, int]] = None  # (batches, streams, steps) of the next set()

    # ------------------------------------------------------------------ the pool
    def _pool_device(self) -> torch.device:
        return torch.device("cpu") if self.device in (None, "auto") else torch.device(self.device)

    def _init_pool(self, frame_shape: tuple[int, ...], dtype: torch.dtype, streams: int) -> None:
        device = self._pool_device()
        slots = self.max_size + self.max_size // SPARE_SLOTS + 2 * self.frame_stack * max(streams, 1)
        self.frames = torch.empty((slots, *frame_shape), dtype=dtype, device=device)
        self.refcount = torch.zeros(slots, dtype=torch.int32, device=device)
        self.slot_written = torch.zeros(slots, dtype=torch.long, device=device)
        self.refs = torch.full((self.max_size, 2 * self.frame_stack), -1, dtype=torch.long, device=device)
        self._free = torch.empty(0, dtype=torch.long, device=device)

    def _grow(self, slots: int) -> None:
        """Room for at least `slots` slots (an eighth more than asked): the pool, its counts and stamps."""
        slots = max(slots, len(self.frames) + len(self.frames) // 8)
        extra = slots - len(self.frames)
        self.frames = torch.cat([self.frames, self.frames.new_empty((extra, *self.frames.shape[1:]))])
        self.refcount = torch.cat([self.refcount, self.refcount.new_zeros(extra)])
        self.slot_written = torch.cat([self.slot_written, self.slot_written.new_zeros(extra)])

    def _allocate(self, frames: torch.Tensor) -> torch.Tensor:
        """Slots holding `frames` [m, c, H, W] (reused free ones first, then new ones)."""
        m = frames.shape[0]
        reused = self._free[max(0, len(self._free) - m) :]
        self._free = self._free[: len(self._free) - len(reused)]
        fresh = m - len(reused)
        if self.slots_used + fresh > len(self.frames):
            self._grow(self.slots_used + fresh)
        new = torch.arange(self.slots_used, self.slots_used + fresh, device=self.frames.device)
        self.slots_used += fresh
        slots = torch.cat([reused, new])
        self.frames_written += m
        self.frames[slots] = frames.to(self.frames.device)
        self.slot_written[slots] = self.frames_written
        return slots

    def _reference(self, slots: torch.Tensor, count: int) -> None:
        """Adds `count` (+1 / -1) to each slot named in `slots` (any shape; -1 entries left out); frees slots
        no row or stream names any more."""
        slots = slots.reshape(-1)
        slots = slots[slots >= 0]
        if not slots.numel():
            return
        self.refcount.index_add_(0, slots, torch.full_like(slots, count, dtype=self.refcount.dtype))
        if count < 0:
            gone = torch.unique(slots)
            gone = gone[self.refcount[gone] == 0]
            self._free = torch.cat([self._free, gone])

    # ------------------------------------------------------------------ TorchRL's storage interface
    def set(self, cursor, data, *, set_cursor: bool = True):
        if (
            not isinstance(data, TensorDictBase)
            or OBSERVATION not in data.keys()
            or NEXT_OBSERVATION not in data.keys(True)
        ):
            raise TypeError("FrameStackStorage stores TensorDicts with an observation and a next observation")
        layout, self.pending_layout = self.pending_layout, None
        index = torch.as_tensor(cursor, dtype=torch.long).reshape(-1)
        rows = data.batch_size.numel() if data.ndim else 1
        if index.numel() != rows or len(torch.unique(index)) != rows:
            raise ValueError("FrameStackStorage writes each row once per call (at most its capacity at a time)")
        obs, nxt = data.get(OBSERVATION), data.get(NEXT_OBSERVATION)
        k = self.frame_stack
        if obs.ndim != 4 or obs.shape[1] % k:
            raise ValueError(f"FrameStackStorage takes [rows, {k} * C, H, W] observations, not {list(obs.shape)}")
        frame_shape = (obs.shape[1] // k, *obs.shape[2:])
        if layout is None or layout[0] * layout[1] * layout[2] != rows:
            layout, streams = (1, rows, 1), False  # rows of unknown streams: each row its own
        else:
            streams = True
        if self.frames is None:  # spare slots for the streams' open stacks (rows of unknown streams grow the pool)
            self._init_pool(frame_shape, obs.dtype, layout[1] if streams else 0)
        elif tuple(self.frames.shape[1:]) != frame_shape or self.frames.dtype != obs.dtype:
            raise ValueError(f"FrameStackStorage holds {tuple(self.frames.shape[1:])} frames, not {frame_shape}")
        device = self.frames.device
        index = index.to(device)
        filled = len(self)  # rows already written before this call (their slots are released first)
        old = self.refs[index[index < filled]] if filled else self.refs[:0]
        super().set(cursor, data.exclude(OBSERVATION, NEXT_OBSERVATION), set_cursor=set_cursor)
        self._reference(old, -1)
        self.refs[index] = -1
        b, n, t = layout
        obs = obs.reshape(b, n, t, k, *frame_shape)
        nxt = nxt.reshape(b, n, t, k, *frame_shape)
        index = index.reshape(b, n, t)
        if streams and (self.windows is None or self.windows.shape[0] != n):
            if self.windows is not None:
                self._reference(self.windows, -1)
            self.windows = torch.full((n, k), -1, dtype=torch.long, device=device)
        for batch in range(b):
            for step in range(t):
                window = self.windows if streams else None
                obs_slots, next_slots = self._add_rows(obs[batch, :, step], nxt[batch, :, step], window)
                self.refs[index[batch, :, step]] = torch.cat([obs_slots, next_slots], 1)
                self._reference(obs_slots, 1)
                self._reference(next_slots, 1)
                if streams:
                    self._reference(next_slots, 1)
                    self._reference(self.windows, -1)
                    self.windows = next_slots

    def _add_rows(self, obs: torch.Tensor, nxt: torch.Tensor, window: Optional[torch.Tensor]):
        """The slots [n, k] of one step's observations and next observations [n, k, c, H, W] of n streams."""
        device = self.frames.device
        obs, nxt = obs.to(device), nxt.to(device)
        n, k = obs.shape[:2]
        obs_slots = torch.full((n, k), -1, dtype=torch.long, device=device)
        if window is not None:
            known = (window >= 0).all(1)
            if known.any():
                same = (self.frames[window[known].clamp(min=0)] == obs[known]).flatten(1).all(1)
                rows = known.nonzero().squeeze(1)[same]
                obs_slots[rows] = window[rows]
        # a frame equal to the one before it in its own stack shares its slot (CatFrames' 'same' padding)
        repeats = (obs[:, 1:] == obs[:, :-1]).flatten(2).all(2)
        obs_slots = self._fill(obs_slots, obs, torch.cat([torch.zeros_like(repeats[:, :1]), repeats], 1))
        # the next observation: the observation shifted by one frame, then the new frame
        next_slots = torch.full((n, k), -1, dtype=torch.long, device=device)
        shifted = (nxt[:, :-1] == obs[:, 1:]).flatten(2).all(2)
        next_slots[:, :-1] = torch.where(shifted, obs_slots[:, 1:], -1)
        repeats = (nxt[:, 1:] == nxt[:, :-1]).flatten(2).all(2)
        next_slots = self._fill(next_slots, nxt, torch.cat([torch.zeros_like(repeats[:, :1]), repeats], 1))
        return obs_slots, next_slots

    def _fill(self, slots: torch.Tensor, frames: torch.Tensor, repeats: torch.Tensor) -> torch.Tensor:
        """`slots` [n, k] with its -1 entries given slots: a frame equal to the one before it (`repeats`) takes that
        one's slot, any other a new one."""
        missing = slots < 0
        if not missing.any():
            return slots
        inherit = missing & repeats
        new = missing & ~inherit
        slots = slots.clone()
        if new.any():
            slots[new] = self._allocate(frames[new])
        if inherit.any():  # the slot of the last frame before it that is not a repeat
            position = torch.arange(slots.shape[1], device=slots.device).expand_as(slots)
            source = torch.where(inherit, 0, position).cummax(1).values
            slots = torch.where(inherit, slots.gather(1, source), slots)
        return slots

    def get(self, index):
        out = super().get(index)
        refs = self.refs[: len(self)]  # as TorchRL's get: indices count the filled rows
        slots = refs[index]
        k = self.frame_stack
        frame_shape = self.frames.shape[1:]
        stacked = self.frames[slots.reshape(-1)].reshape(*slots.shape[:-1], 2, k * frame_shape[0], *frame_shape[1:])
        out.set(OBSERVATION, stacked[..., 0, :, :, :])
        out.set(NEXT_OBSERVATION, stacked[..., 1, :, :, :])
        return out

    def nbytes(self) -> int:
        """Bytes of the tensors held: the rows' fields, the frame pool, its slot tables and the streams' ends."""
        total = 0
        if self.initialized:
            total += sum(v.numel() * v.element_size() for v in self._storage.values(True, True))
        for tensor in (self.frames, self.refs, self.refcount, self.slot_written, self.windows, self._free):
            if tensor is not None:
                total += tensor.numel() * tensor.element_size()
        return total

    # ------------------------------------------------------------------ checkpoints (unified.loop.buffer_store)
    def load_frames(self, frames: torch.Tensor, refs: torch.Tensor, windows: Optional[torch.Tensor], written: int):
        """Puts a saved pool back: frames [slots_used, c, H, W], refs [len(self), 2k] (of the rows already set),
        windows [streams, k] or None, and the frames_written count; counts and free slots are rebuilt from them."""
        length = refs.shape[0]
        self._init_pool(tuple(frames.shape[1:]), frames.dtype, 0 if windows is None else windows.shape[0])
        if frames.shape[0] > len(self.frames):
            self._grow(frames.shape[0])
        self.frames[: frames.shape[0]] = frames.to(self.frames.device)
        self.slots_used, self.frames_written = frames.shape[0], written
        self.refs[:length] = refs.to(self.refs.device)
        self._reference(self.refs[:length], 1)
        self.windows = None if windows is None else windows.to(self.refs.device)
        if self.windows is not None:
            self._reference(self.windows, 1)
        used = torch.arange(self.slots_used, device=self.refcount.device)
        self._free = used[self.refcount[: self.slots_used] == 0]


class FrameStackReplayBuffer(TensorDictReplayBuffer):
    """TensorDictReplayBuffer over a FrameStackStorage; `extend` takes the collector's [.., num_envs, T] batches
    whole (rows in the order of .reshape(-1)), so each env's frames are linked to its previous step's."""

    takes_streams = True  # Algorithm.store_batch hands it batches unflattened

    def extend(self, data, *args, **kwargs):
        if isinstance(data, TensorDictBase) and data.ndim >= 2:
            batches = data.batch_size[:-2].numel()
            self.storage.pending_layout = (batches, data.shape[-2], data.shape[-1])
            data = data.reshape(-1)
        try:
            return super().extend(data, *args, **kwargs)
        finally:
            self.storage.pending_layout = None


def frame_stack_buffer(capacity: int, frame_stack: int, batch_size: int, device) -> FrameStackReplayBuffer:
    return FrameStackReplayBuffer(
        storage=FrameStackStorage(capacity, frame_stack, device=device), batch_size=batch_size
    )


__all__ = ["FrameStackReplayBuffer", "FrameStackStorage", "TensorDict", "frame_stack_buffer"]
