"""network=dict (what network=auto picks for dict observations, e.g. env=robotics): one encoder per
observation key, their features concatenated, then fully connected layers.

A key's encoder: the CNN's conv stack (`encoder`, `downsample` as network=cnn's) for images [C, H, W],
a flatten for vectors (as SB3's CombinedExtractor: the fully connected layers after the join are the
vectors' MLP). Keys are read in the env's order (unified.envs.base.observation_keys), so a network's
inputs and its in_keys line up. Hand-written: TorchRL has no module that encodes several keys apart and joins them.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from unified.common.errors import UserError
from unified.config.settings import positive
from unified.networks.base import NETWORKS, Network, NetworkConfig, hidden_layers, is_dict_shape, is_image_shape
from unified.networks.cnn import make_encoder


@dataclass
class DictNetworkConfig(NetworkConfig):
    name: str = "dict"
    hidden: list[int] = positive(factory=lambda: [64, 64], high=65536)  # the layers after the keys' features join
    activation: str = "tanh"
    encoder: str = "nature"  # image keys: the conv stack (as network=cnn's)
    downsample: int = positive(1, high=1024)  # image keys: average-pool each frame by this factor first


class KeyEncoders(nn.Module):
    """One encoder per observation key (in `keys`' order); forward(*inputs) -> their features joined, [..., out]."""

    def __init__(self, cfg, obs_shapes: dict):
        super().__init__()
        self.keys = list(obs_shapes)
        encoders, self.out_features = [], 0
        for key, shape in obs_shapes.items():
            if is_image_shape(shape):
                encoder = make_encoder(cfg, shape)
                self.out_features += encoder.out_features
            else:
                encoder = nn.Flatten(-len(shape)) if len(shape) > 1 else nn.Identity()
                self.out_features += int(torch.Size(shape).numel())
            encoders.append(encoder)
        self.encoders = nn.ModuleList(encoders)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return torch.cat([encoder(x.float()) for encoder, x in zip(self.encoders, inputs)], dim=-1)


class DictBody(nn.Module):
    """The keys' encoders, then the fully connected `head` on their joined features."""

    def __init__(self, encoders: KeyEncoders, head: nn.Module):
        super().__init__()
        self.encoders, self.head = encoders, head

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoders(*inputs))


@NETWORKS.register("dict", config=DictNetworkConfig)
class DictNetwork(Network):
    takes_dicts = True

    @staticmethod
    def build(cfg, obs_shape, out_features: int, out_key: str, in_key: str = "observation", dropout: float = 0.0):
        if not is_dict_shape(obs_shape):
            raise UserError(
                f"network=dict needs dict observations (env=robotics), this env gives shape {list(obs_shape)}; "
                "use network=auto"
            )
        encoders = KeyEncoders(cfg, obs_shape)
        head = hidden_layers(cfg, encoders.out_features, out_features, dropout)
        return TensorDictModule(DictBody(encoders, head), in_keys=list(obs_shape), out_keys=[out_key])
