"""Episode returns from batches of rewards and done flags, with open episodes carried between batches."""

from __future__ import annotations

from typing import Optional

import numpy as np
import torch


def episode_returns(rewards: torch.Tensor, dones: torch.Tensor, running: Optional[torch.Tensor] = None) -> list[float]:
    """Returns of the episodes ending in rewards/dones [envs, T], in the order they ended (by step,
    then env); `running` [envs] carries the open episodes' partial returns in and out (in place).
    Vectorised over T: a Python loop over the steps is the cost of a whole PPO update's bookkeeping."""
    running = torch.zeros(rewards.shape[0], dtype=torch.float64) if running is None else running
    r = rewards.double().cpu().numpy()
    d = dones.cpu().numpy().astype(bool)
    total = np.cumsum(r, axis=1) + running.numpy()[:, None]  # each env's return since its open episode began
    envs, steps = np.nonzero(d)  # env-major: each env's episode ends in time order
    if len(envs) == 0:
        running.copy_(torch.from_numpy(total[:, -1]))
        return []
    at_end = total[envs, steps]
    first = np.r_[True, envs[1:] != envs[:-1]]  # an env's first ending in this batch
    returns = at_end - np.where(first, 0.0, np.r_[0.0, at_end[:-1]])
    last = np.r_[envs[1:] != envs[:-1], True]  # an env's last ending
    before_open = np.zeros(len(r))
    before_open[envs[last]] = at_end[last]
    running.copy_(torch.from_numpy(total[:, -1] - before_open))
    return returns[np.lexsort((envs, steps))].tolist()
