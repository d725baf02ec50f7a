"""network=auto (the default): the CNN for image observations [C, H, W], the MLP for vectors, network=dict (one
encoder per key) for dict observations.

It is resolved before anything is built (unified.networks.base.resolve_network, called by the
experiment right after the env exists): the run then holds, and its config.yaml names, the concrete
network with that network's own defaults; a value given as network.KEY=VALUE that the chosen
network's schema has is kept (network.hidden=[256]: the CNN's or the MLP's fully connected layers).
Its schema holds the fields of both candidates, each unset (None), so that each such override composes
and any value given, even one equal to a candidate's default, is the user's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Optional

from unified.config.settings import positive
from unified.networks import cnn, dict_obs, mlp  # noqa: F401  (registered before auto can pick them)
from unified.networks.base import NETWORKS, Network, NetworkConfig, is_dict_shape, is_image_shape


@dataclass
class AutoConfig(NetworkConfig):
    """The candidates' fields (tests/algorithms/test_networks.py checks it covers both); one left unset (None)
    takes the chosen network's own default (e.g. the CNN's hidden=[512], activation=relu)."""

    name: str = "auto"
    hidden: Optional[list[int]] = positive(
        None, high=65536, example=[64, 64]
    )  # as the chosen network's; None: its default
    activation: Optional[str] = None  # as the chosen network's; None: its default
    encoder: Optional[str] = None  # images: as network=cnn's; None: its default
    downsample: Optional[int] = positive(None, high=1024, example=2)  # images: as network=cnn's; None: its default


@NETWORKS.register("auto", config=AutoConfig)
class AutoNetwork(Network):
    chooses = True
    for_images: ClassVar[str] = "cnn"
    for_vectors: ClassVar[str] = "mlp"

    for_dicts: ClassVar[str] = "dict"

    @classmethod
    def choose(cls, obs_shape) -> Optional[str]:
        if is_dict_shape(obs_shape):
            return cls.for_dicts
        return cls.for_images if is_image_shape(obs_shape) else cls.for_vectors

    @staticmethod
    def build(cfg, obs_shape, out_features: int, out_key: str, in_key: str = "observation", dropout: float = 0.0):
        from unified.networks.base import resolve_network

        resolved = resolve_network(cfg, obs_shape)
        shape = obs_shape if is_dict_shape(obs_shape) else tuple(obs_shape)
        return NETWORKS[resolved.name].target.build(
            resolved, shape, out_features, out_key, in_key=in_key, dropout=dropout
        )
