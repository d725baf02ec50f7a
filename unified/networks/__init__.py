"""Networks chosen by config (`network=mlp|cnn|lstm`), sized from the env's specs."""

import copy

from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn

from unified.errors import UserError
from unified.networks.base import NETWORKS, NetworkConfig, activation_class
from unified.networks import cnn, lstm, mlp  # noqa: F401  (registers each kind)

__all__ = ["NETWORKS", "NetworkConfig", "build_network", "build_trunk", "is_recurrent"]


def build_network(cfg: NetworkConfig, obs_shape, out_features: int, out_key: str, dropout: float = 0.0):
    """A TensorDict module reading "observation" and writing `out_key` ([..., out_features])."""
    return NETWORKS[cfg.name].target.build(cfg, tuple(obs_shape), out_features, out_key, dropout=dropout)


def is_recurrent(cfg: NetworkConfig) -> bool:
    return NETWORKS[cfg.name].target.recurrent


def build_trunk(cfg: NetworkConfig, obs_shape) -> TensorDictModule:
    """The network of `cfg` without its output layer, for heads to share (an actor's and a
    critic's): reads "observation" (and an LSTM's state), writes "trunk", [..., trunk.out_features]:
    the last hidden layer's activations, or for an LSTM without hidden layers after it its output."""
    hidden = list(cfg.hidden)
    trunk_cfg = copy.deepcopy(cfg)
    trunk_cfg.hidden = hidden[:-1]
    if hidden:
        net = build_network(trunk_cfg, obs_shape, hidden[-1], "trunk")
        act = activation_class(cfg.activation)()
        if isinstance(net, TensorDictSequential):  # an LSTM's stack of modules
            trunk = TensorDictSequential(net, TensorDictModule(act, in_keys=["trunk"], out_keys=["trunk"]))
        else:
            trunk = TensorDictModule(nn.Sequential(net.module, act), in_keys=list(net.in_keys), out_keys=["trunk"])
        trunk.out_features = hidden[-1]
    elif is_recurrent(cfg):
        trunk = build_network(trunk_cfg, obs_shape, 0, "trunk")  # 0: no output layer (LSTMNetwork)
        trunk.out_features = cfg.hidden_size
    else:
        raise UserError("algo.shared_network=true needs at least one hidden layer to share (network.hidden is empty)")
    return trunk
