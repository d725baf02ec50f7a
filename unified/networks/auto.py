"""network=auto (the default): the CNN for image observations [C, H, W], the MLP for vectors.

It is resolved before anything is built (unified.networks.base.resolve_network, called by the
experiment right after the env exists): the run then holds, and its config.yaml names, the concrete
network with that network's own defaults; a value given as network.KEY=VALUE that the chosen
network's schema has is kept (network.hidden=[256]: the CNN's or the MLP's fully connected layers).
Its schema holds the fields of both candidates, so that each such override composes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Optional

from unified.config import positive
from unified.networks.base import NETWORKS, Network, NetworkConfig, is_image_shape
from unified.networks import cnn, mlp  # noqa: F401  (registered before auto can pick them)


@dataclass
class AutoConfig(NetworkConfig):
    """The candidates' fields (tests/test_networks.py checks it covers both); a value left at this
    default becomes the chosen network's own default (e.g. the CNN's hidden=[512], activation=relu)."""

    name: str = "auto"
    encoder: str = "nature"  # images: as network=cnn's
    downsample: int = positive(1, high=1024)  # images: as network=cnn's


@NETWORKS.register("auto", config=AutoConfig)
class AutoNetwork(Network):
    chooses = True
    for_images: ClassVar[str] = "cnn"
    for_vectors: ClassVar[str] = "mlp"

    @classmethod
    def choose(cls, obs_shape) -> Optional[str]:
        return cls.for_images if is_image_shape(obs_shape) else cls.for_vectors

    @staticmethod
    def build(cfg, obs_shape, out_features: int, out_key: str, in_key: str = "observation", dropout: float = 0.0, fast: bool = True):
        from unified.networks.base import resolve_network

        resolved = resolve_network(cfg, obs_shape)
        return NETWORKS[resolved.name].target.build(resolved, tuple(obs_shape), out_features, out_key, in_key=in_key,
                                                    dropout=dropout, fast=fast)
