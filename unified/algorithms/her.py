"""Hindsight experience replay (`algo.her=true`) for SAC, TD3, DDPG and DQN on goal envs.

Andrychowicz et al., "Hindsight Experience Replay", NeurIPS 2017. TorchRL's `HERReplayBuffer` relabels a share
k / (k + 1) of each sampled batch (`algo.her_k`, SB3's n_sampled_goal) with a goal achieved later in the same
episode (`algo.her_strategy`: future | final | episode | random) and recomputes the reward with the env's
compute_reward. As in SB3's HerReplayBuffer, the goal is the achieved goal *after* a transition (the
("next", "achieved_goal") of a step between the sampled one and the episode's end).

What TorchRL's buffer cannot do: it finds episodes as runs of rows between done flags of a 1-d storage written in
time order, while the collector steps N env copies at once, so the rows of one episode are interleaved with the
other copies'. `StreamHERReplayBuffer` keeps TorchRL's storage, sampler, relabelling and strategies and replaces
only the episode lookup: it takes the collector's [.., N, T] batches whole, so the row a copy's step went to
follows from the write count (block b of N x T rows, copy c, step t), and each copy's rows form one time line
(SB3's per-env layout, without a second storage), on which episodes are runs between that copy's done flags. A
goal is then drawn from the same copy's same episode, never across copies, episodes or the ring's overwritten
rows. Its rows and counters are a plain 1-d round-robin buffer's, so checkpoints save and restore it as any other
(unified/loop/buffer_store.py), and the layout (N, T) follows from the next extend.
"""

from __future__ import annotations

from typing import Callable, Optional

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage
from torchrl.data.replay_buffers import HERReplayBuffer
from torchrl.data.replay_buffers.her import HindsightStrategy

from unified.common.errors import UserError
from unified.config.settings import Choice

DESIRED_GOAL, ACHIEVED_GOAL = "desired_goal", "achieved_goal"
GOAL_KEYS = ("observation", ACHIEVED_GOAL, DESIRED_GOAL)


class HerStrategy(Choice):
    future = "future"  # a goal achieved at this step or later in the episode (the paper's best)
    final = "final"  # the episode's last achieved goal
    episode = "episode"  # any goal achieved in the episode
    random = "random"  # any goal achieved anywhere in the buffer


# a goal env's reward: (achieved goals [B, g], desired goals [B, g]) -> rewards [B]
GoalReward = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


class StreamHERReplayBuffer(HERReplayBuffer):
    """HERReplayBuffer whose episodes are each env copy's runs of steps between its done flags (see the module's
    docstring); `extend` takes [.., num_envs, T] batches (rows stored in the order of .reshape(-1))."""

    takes_streams = True  # Algorithm.store_batch hands it batches unflattened

    def __init__(self, goal_reward: GoalReward, *, her_k: int, strategy: str, storage, batch_size: int):
        super().__init__(
            self._relabelled_reward,
            her_ratio=her_k / (her_k + 1),
            strategy=HindsightStrategy(str(strategy)),
            goal_key=DESIRED_GOAL,
            achieved_goal_key=("next", ACHIEVED_GOAL),
            storage=storage,
            batch_size=batch_size,
        )
        self.goal_reward = goal_reward
        self.layout: Optional[tuple[int, int]] = None  # (copies N, steps T) of every extend
        self.stream_times = 0  # S: steps each copy has written so far (the time line's length)
        self.first_times: Optional[torch.Tensor] = None  # [N]: each copy's oldest step still in the ring

    def _relabelled_reward(self, relabelled: TensorDictBase) -> torch.Tensor:
        reward = relabelled.get(self.reward_key)
        new = self.goal_reward(relabelled.get(("next", ACHIEVED_GOAL)), relabelled.get(DESIRED_GOAL))
        return torch.as_tensor(new, dtype=reward.dtype, device=reward.device).reshape(reward.shape)

    def extend(self, data, *args, **kwargs):
        if not isinstance(data, TensorDictBase) or data.ndim < 2:
            raise ValueError("StreamHERReplayBuffer.extend takes [.., num_envs, T] batches of the collector")
        layout = (int(data.shape[-2]), int(data.shape[-1]))
        if self.layout is not None and layout != self.layout:
            raise ValueError(f"StreamHERReplayBuffer holds batches of {self.layout} (copies, steps), not {layout}")
        self.layout = layout
        return super().extend(data.reshape(-1), *args, **kwargs)

    # ------------------------------------------------------------------ rows <-> each copy's time line
    def _write_counts(self, rows: torch.Tensor) -> torch.Tensor:
        """The write count at which each storage row was last written."""
        capacity, written = int(self.storage.max_size), self._written()
        if written <= capacity:
            return rows
        oldest = written - capacity
        return oldest + (rows - oldest) % capacity

    def _written(self) -> int:
        return int(self.writer._write_count)

    def rows_to_keys(self, rows: torch.Tensor) -> torch.Tensor:
        """Storage rows -> keys copy * S + step: each copy's steps in time order, one copy after another."""
        copies, steps = self.layout
        w = self._write_counts(rows.to("cpu", torch.long))
        block, within = w // (copies * steps), w % (copies * steps)
        return (within // steps) * self.stream_times + block * steps + within % steps

    def keys_to_rows(self, keys: torch.Tensor) -> torch.Tensor:
        copies, steps = self.layout
        copy, time = keys // self.stream_times, keys % self.stream_times
        w = ((time // steps) * copies + copy) * steps + time % steps
        return w % int(self.storage.max_size)

    # ------------------------------------------------------------------ TorchRL's episode lookup, per copy
    def _storage_cache_key(self, storage) -> tuple:
        return (self._written(), len(storage))

    def _build_episode_cache(self, storage) -> torch.Tensor:
        """Sorted keys of every episode's last step: each copy's done steps and its newest step (an open episode)."""
        length = len(storage)
        if length == 0:
            return torch.zeros(0, dtype=torch.long)
        if self.layout is None:
            raise RuntimeError("StreamHERReplayBuffer samples after an extend (the batches' layout comes from it)")
        copies, steps = self.layout
        block, written = copies * steps, self._written()
        if written % block:
            raise RuntimeError(f"StreamHERReplayBuffer's write count {written} is not whole [{copies}, {steps}] blocks")
        self.stream_times = written // block * steps
        oldest = written - length  # the write count of the oldest row still held
        first_block, first_within = divmod(oldest, block)
        copy_start = torch.arange(copies) * steps
        offset = (first_within - copy_start).clamp(min=0)
        self.first_times = torch.where(offset >= steps, (first_block + 1) * steps, first_block * steps + offset)
        held = storage[:]
        done, terminated = held.get(self.end_key), held.get(self._terminated_key(), None)
        boundary = done.bool() if terminated is None else done.bool() | terminated.bool()
        rows = boundary.reshape(length, -1).any(-1).to("cpu").nonzero().reshape(-1)
        ends = torch.cat([self.rows_to_keys(rows), torch.arange(copies) * self.stream_times + self.stream_times - 1])
        return torch.unique(ends)  # sorted

    def _get_episode_range(self, idx: torch.Tensor, episode_ends: torch.Tensor):
        """(first key, last key) of each sampled row's episode on its copy's time line."""
        keys = self.rows_to_keys(idx)
        position = torch.searchsorted(episode_ends, keys)  # the first episode end at or after the row
        end = episode_ends[position]
        start = torch.where(position > 0, episode_ends[(position - 1).clamp(min=0)] + 1, 0)
        copy = keys // self.stream_times
        start = torch.maximum(start, copy * self.stream_times + self.first_times[copy])  # not the overwritten rows
        return start, end

    def _sample_goal_indices(self, her_idx, ep_starts, ep_ends, storage_len):
        if self.strategy == HindsightStrategy.RANDOM:
            return super()._sample_goal_indices(her_idx, ep_starts, ep_ends, storage_len)
        keys = super()._sample_goal_indices(self.rows_to_keys(her_idx), ep_starts, ep_ends, storage_len)
        return self.keys_to_rows(keys).to(her_idx.device)


def her_replay_buffer(
    capacity: int, batch_size: int, device, goal_reward: GoalReward, her_k: int, strategy: str
) -> StreamHERReplayBuffer:
    return StreamHERReplayBuffer(
        goal_reward,
        her_k=her_k,
        strategy=strategy,
        storage=LazyTensorStorage(capacity, device=device),
        batch_size=batch_size,
    )


def check_her(algo_name: str, env_name: str, observation_keys, goal_reward: Optional[GoalReward]) -> None:
    """algo.her=true needs an env that observes a goal dict and says how it rewards a goal: one line if not."""
    missing = [key for key in GOAL_KEYS if key not in set(observation_keys)]
    if missing or goal_reward is None:
        raise UserError(
            f"algo.her=true needs a goal env (observations {', '.join(GOAL_KEYS)} and a compute_reward), "
            f"env={env_name} has {'no ' + ', '.join(missing) if missing else 'no compute_reward'}; "
            "use env=robotics (Fetch*, PointMaze_*, AntMaze_*) or env=bitflip, or drop algo.her"
        )
