"""The Nature-DQN convolutional stack (Mnih et al., 2015) followed by fully connected layers.

Images arrive as [C, H, W] (C = stacked frames), either uint8 (scaled to [0, 1] here, so that
replay buffers keep the compact uint8 form) or float already in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MLP

from unified.networks.base import NETWORKS, NetworkConfig, activation_class


@dataclass
class CNNConfig(NetworkConfig):
    name: str = "cnn"
    hidden: list[int] = field(default_factory=lambda: [512])
    activation: str = "relu"


class NatureEncoder(nn.Module):
    """conv 32x8x8/4, conv 64x4x4/2, conv 64x3x3/1, each with ReLU, then flatten."""

    def __init__(self, obs_shape):
        super().__init__()
        channels = obs_shape[0]
        self.convs = nn.Sequential(
            nn.Conv2d(channels, 32, 8, stride=4), nn.ReLU(),
            nn.Conv2d(32, 64, 4, stride=2), nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=1), nn.ReLU(),
        )
        with torch.no_grad():
            self.out_features = self.convs(torch.zeros(1, *obs_shape)).numel()

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        batch = pixels.shape[:-3]
        x = pixels.reshape(-1, *pixels.shape[-3:])
        x = x.float() / 255.0 if x.dtype == torch.uint8 else x.float()
        return self.convs(x).reshape(*batch, -1)


def cnn_body(cfg: NetworkConfig, obs_shape, out_features: int, dropout: float = 0.0) -> nn.Module:
    encoder = NatureEncoder(obs_shape)
    head = MLP(in_features=encoder.out_features, out_features=out_features, num_cells=list(cfg.hidden),
               activation_class=activation_class(cfg.activation), dropout=dropout or None)
    return nn.Sequential(encoder, head)


@NETWORKS.register("cnn", config=CNNConfig)
class CNNNetwork:
    recurrent = False

    @staticmethod
    def build(cfg: CNNConfig, obs_shape, out_features: int, out_key: str, in_key: str = "observation", dropout: float = 0.0):
        if len(obs_shape) != 3:
            from unified.errors import UserError

            raise UserError(f"network=cnn needs image observations [C, H, W], this env gives shape {list(obs_shape)}; use network=mlp")
        return TensorDictModule(cnn_body(cfg, obs_shape, out_features, dropout), in_keys=[in_key], out_keys=[out_key])
