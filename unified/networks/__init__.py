"""Networks chosen by config (`network=mlp|cnn|lstm`), sized from the env's specs."""

from unified.networks.base import NETWORKS, NetworkConfig
from unified.networks import cnn, lstm, mlp  # noqa: F401  (registers each kind)

__all__ = ["NETWORKS", "NetworkConfig", "build_network"]


def build_network(cfg: NetworkConfig, obs_shape, out_features: int, out_key: str, dropout: float = 0.0):
    """A TensorDict module reading "observation" and writing `out_key` ([..., out_features])."""
    return NETWORKS[cfg.name].target.build(cfg, tuple(obs_shape), out_features, out_key, dropout=dropout)


def is_recurrent(cfg: NetworkConfig) -> bool:
    return NETWORKS[cfg.name].target.recurrent
