"""The network registry and the config fields every network kind shares.

A network kind is a class with `build(cfg, obs_shape, out_features, out_key, ...)` returning a
TensorDict module that reads "observation" and writes `out_key`. Shapes come from the env's
specs at build time, never from yaml.
"""

from __future__ import annotations

from dataclasses import dataclass

from omegaconf import MISSING
from torch import nn

from unified.config import positive
from unified.registry import Registry

NETWORKS: Registry[type] = Registry("network")

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}


@dataclass
class NetworkConfig:
    name: str = MISSING  # the option's name (a key of NETWORKS)
    hidden: list[int] = positive(factory=lambda: [64, 64], high=65536)  # widths of the fully connected layers
    activation: str = "tanh"  # tanh | relu | elu


def activation_class(name: str) -> type[nn.Module]:
    from unified.errors import UserError

    if name not in ACTIVATIONS:
        raise UserError(f"unknown network.activation {name!r}; choose one of: {', '.join(ACTIVATIONS)}")
    return ACTIVATIONS[name]
