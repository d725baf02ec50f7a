"""Convolutional encoders followed by fully connected layers.

`network.encoder` picks the conv stack: `nature` (default), the Nature-DQN stack of Mnih et al.
(2015), or `nips`, the smaller stack of the first Atari DQN (Mnih et al., "Playing Atari with Deep
Reinforcement Learning", NIPS workshop 2013): conv 16x8x8/4, conv 32x4x4/2. `network.downsample`
(default 1: none) average-pools each frame by that factor before the convs, e.g. 2 turns Catch's
80x80 screens into 40x40 (its 4x4 ball stays a 2x2 blob: nothing the task needs is lost), about
4x fewer multiply-adds in every conv.

Images arrive as [C, H, W] (C = stacked frames), either uint8 (scaled to [0, 1] here, so that
replay buffers keep the compact uint8 form) or float already in [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from unified.common.errors import UserError
from unified.config.settings import positive
from unified.networks.base import NETWORKS, Network, NetworkConfig, hidden_layers

# (out channels, kernel, stride) of each conv layer, each followed by a ReLU
ENCODERS = {
    "nature": [(32, 8, 4), (64, 4, 2), (64, 3, 1)],  # Mnih et al. 2015
    "nips": [(16, 8, 4), (32, 4, 2)],  # Mnih et al. 2013
}


@dataclass
class CNNConfig(NetworkConfig):
    name: str = "cnn"
    hidden: list[int] = positive(factory=lambda: [512], high=65536)
    activation: str = "relu"
    encoder: str = "nature"  # nature (Mnih et al. 2015) | nips (Mnih et al. 2013: 2 smaller convs, cheaper)
    downsample: int = positive(
        1, high=1024
    )  # average-pool each frame by this factor before the convs (1: full resolution)


class ConvEncoder(nn.Module):
    """Optional average pooling, then conv layers (each with ReLU), then flatten."""

    def __init__(self, obs_shape, layers=ENCODERS["nature"], downsample: int = 1):
        super().__init__()
        if downsample < 1:
            raise UserError(f"network.downsample must be >= 1 (got {downsample})")
        channels, mods = obs_shape[0], []
        if downsample > 1:
            mods.append(nn.AvgPool2d(downsample))
        for out, kernel, stride in layers:
            mods += [nn.Conv2d(channels, out, kernel, stride=stride), nn.ReLU()]
            channels = out
        self.convs = nn.Sequential(*mods)
        try:
            with torch.no_grad():
                self.out_features = self.convs(torch.zeros(1, *obs_shape)).numel()
        except RuntimeError:
            raise UserError(
                f"network: frames of shape {list(obs_shape)} are too small for these convs "
                f"(downsample={downsample}); use a smaller network.downsample"
            ) from None

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        batch = pixels.shape[:-3]
        x = pixels.reshape(-1, *pixels.shape[-3:])
        x = x.float().div_(255.0) if x.dtype == torch.uint8 else x.float()
        return self.convs(x).reshape(*batch, -1)


class NatureEncoder(ConvEncoder):
    """conv 32x8x8/4, conv 64x4x4/2, conv 64x3x3/1, each with ReLU, then flatten."""

    def __init__(self, obs_shape):
        super().__init__(obs_shape, ENCODERS["nature"])


def make_encoder(cfg: NetworkConfig, obs_shape) -> ConvEncoder:
    name = getattr(cfg, "encoder", "nature")
    if name not in ENCODERS:
        raise UserError(f"unknown network.encoder {name!r}; choose one of: {', '.join(ENCODERS)}")
    return ConvEncoder(obs_shape, ENCODERS[name], int(getattr(cfg, "downsample", 1)))


def cnn_body(cfg: NetworkConfig, obs_shape, out_features: int, dropout: float = 0.0) -> nn.Module:
    encoder = make_encoder(cfg, obs_shape)
    return nn.Sequential(encoder, hidden_layers(cfg, encoder.out_features, out_features, dropout))


@NETWORKS.register("cnn", config=CNNConfig)
class CNNNetwork(Network):
    image_input = True

    @staticmethod
    def build(
        cfg: CNNConfig, obs_shape, out_features: int, out_key: str, in_key: str = "observation", dropout: float = 0.0
    ):
        if len(obs_shape) != 3:
            raise UserError(
                f"network=cnn needs image observations [C, H, W], this env gives shape {list(obs_shape)}; "
                "use network=mlp"
            )
        return TensorDictModule(cnn_body(cfg, obs_shape, out_features, dropout), in_keys=[in_key], out_keys=[out_key])
