"""Fully connected network on vector observations (flattened if they have more dimensions)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from tensordict.nn import TensorDictModule
from torch import nn

from unified.networks.base import NETWORKS, Network, NetworkConfig, hidden_layers


@dataclass
class MLPConfig(NetworkConfig):
    name: str = "mlp"


@NETWORKS.register("mlp", config=MLPConfig)
class MLPNetwork(Network):
    """Vector observations, no state (the Network defaults)."""

    @staticmethod
    def build(
        cfg: MLPConfig, obs_shape, out_features: int, out_key: str, in_key: str = "observation", dropout: float = 0.0
    ):
        layers = []
        if len(obs_shape) > 1:
            layers.append(nn.Flatten(-len(obs_shape)))
        layers.append(hidden_layers(cfg, math.prod(obs_shape), out_features, dropout))
        return TensorDictModule(nn.Sequential(*layers), in_keys=[in_key], out_keys=[out_key])
