"""What the algorithms, networks and run metadata need to know of an env's action spec."""

from __future__ import annotations

from torchrl.data import Categorical, OneHot, TensorSpec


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
