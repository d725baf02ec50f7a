"""What the algorithms, networks and run metadata need to know of an env's action spec, and the one check that
loaded transitions (a dataset, a restored replay buffer) fit it."""

from __future__ import annotations

from typing import Optional

import torch
from torchrl.data import Categorical, OneHot, TensorSpec

from unified.common.errors import UserError


def is_discrete(action_spec: TensorSpec) -> bool:
    return isinstance(action_spec, (Categorical, OneHot))


def num_actions(action_spec: TensorSpec) -> int:
    """Discrete: the number of actions; continuous: the action vector's length."""
    if is_discrete(action_spec):
        return int(action_spec.space.n)
    return int(action_spec.shape[-1])


def action_spec_label(action_spec: TensorSpec) -> str:
    """The action space in a few characters (its spec class and shape), as run metadata records it."""
    return repr(action_spec.__class__.__name__) + str(list(action_spec.shape))


FLAG_KEYS = ("done", "terminated", "truncated")  # a key ending in one of these holds episode-end flags


def check_transitions(
    data,
    action_spec: Optional[TensorSpec],
    where: str,
    fix: str,
    index_limit: Optional[int] = None,
    observation_keys: tuple = (),
) -> None:
    """Refuses loaded transitions (a dataset's rows, a restored replay buffer's) that no env with
    `action_spec` could have produced: a discrete action out of range (an index, or a one-hot row that is
    not exactly one 1), a continuous one nan, inf or outside the spec's bounds, a non-finite reward, a
    done flag that is not a boolean, an "index" outside [0, index_limit), a float observation of
    `observation_keys` (each key now and next: a dict observation's) missing or nan / inf. action_spec None:
    the actions are not looked at (a dataset before it meets its env). Damage is a UserError:
    "{where}: {problem}; {fix}". Sizes and dtypes of the files were checked before this; these are values."""

    def bad(problem: str) -> UserError:
        return UserError(f"{where}: {problem}; {fix}")

    rows = data.batch_size[0] if len(data.batch_size) else 0
    if rows == 0:
        return
    keys = set(data.keys(include_nested=True, leaves_only=True))
    if "action" in keys and action_spec is not None:
        _check_actions(data.get("action"), action_spec, bad)
    for key in sorted(keys, key=str):
        name = key if isinstance(key, str) else "/".join(key)
        leaf = key if isinstance(key, str) else key[-1]
        value = data.get(key)
        if leaf in FLAG_KEYS:
            if value.dtype != torch.bool:
                raise bad(f"{name} holds {str(value.dtype).replace('torch.', '')}, not true/false flags")
            if value.numel() and int(value.view(torch.uint8).max()) > 1:  # bytes other than 0 / 1 read as bool
                raise bad(f"{name} holds values other than true/false: it is damaged")
        elif leaf == "reward" and value.is_floating_point() and not bool(torch.isfinite(value).all()):
            raise bad(f"{name} holds nan or inf rewards: it is damaged")
    for key in observation_keys:
        for entry in (key, ("next", key)):
            name = entry if isinstance(entry, str) else "/".join(entry)
            if entry not in keys:
                raise bad(f"it holds no {name} observations")
            value = data.get(entry)
            if value.is_floating_point() and not bool(torch.isfinite(value).all()):
                raise bad(f"{name} holds nan or inf observations: it is damaged")
    if index_limit is not None and "index" in keys:
        index = data.get("index")
        if index.is_floating_point() or index.dtype == torch.bool:
            raise bad(f"index holds {str(index.dtype).replace('torch.', '')}, not whole numbers")
        if index.numel() and (int(index.min()) < 0 or int(index.max()) >= index_limit):
            raise bad(
                f"index holds {int(index.min())}..{int(index.max())}, outside 0..{index_limit - 1}: it is damaged"
            )


def _check_actions(action: torch.Tensor, action_spec: TensorSpec, bad) -> None:
    want = tuple(action_spec.shape)
    if tuple(action.shape[1:]) != want:
        raise bad(f"its actions have shape {list(action.shape[1:])}, this env's {list(want)}")
    if not action.numel():
        return
    if isinstance(action_spec, OneHot):
        n = int(action_spec.space.n)
        values = action.to(torch.int64) if action.dtype == torch.bool else action
        whole = (values == 0) | (values == 1)
        if not bool(whole.all()) or not bool((values.sum(-1) == 1).all()):
            raise bad(f"an action is not a one-hot row of {n} choices: it is damaged")
        return
    if isinstance(action_spec, Categorical):
        n = int(action_spec.space.n)
        if action.is_floating_point():
            if not bool(torch.isfinite(action).all()) or not bool((action == action.round()).all()):
                raise bad("an action is not a whole number: it is damaged")
        low, high = action.min(), action.max()
        if low < 0 or high >= n:
            raise bad(f"actions range over {low.item()}..{high.item()}, this env's are 0..{n - 1}: it is damaged")
        return
    if not action.is_floating_point():
        raise bad(f"its actions are {str(action.dtype).replace('torch.', '')}, this env's are continuous")
    if not bool(torch.isfinite(action).all()):
        raise bad("an action is nan or inf: it is damaged")
    space = getattr(action_spec, "space", None)
    low, high = getattr(space, "low", None), getattr(space, "high", None)
    if low is not None and high is not None:
        low, high = low.to(action.device, action.dtype), high.to(action.device, action.dtype)
        if not bool(((action >= low) & (action <= high)).all()):
            raise bad(
                f"actions range over {action.min().item():.4g}..{action.max().item():.4g}, outside this env's "
                f"bounds {low.min().item():.4g}..{high.max().item():.4g}: it is damaged"
            )
