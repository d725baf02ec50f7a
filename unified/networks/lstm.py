"""LSTM network: (CNN encoder for images: `encoder`, `downsample` as network=cnn) -> TorchRL LSTMModule -> fully
connected head.

The recurrent state lives in the tensordict under `<out_key>_h` / `<out_key>_c`, so an actor
and a critic can each own one. The env needs the module's primer and an InitTracker; the
experiment adds both (`torchrl.modules.get_primers_from_module`). Training on sequences goes
through `torchrl.modules.set_recurrent_mode(True)`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import MLP, LSTMModule

from unified.config.settings import positive
from unified.networks.base import NETWORKS, Network, NetworkConfig, activation_class
from unified.networks.cnn import make_encoder


@dataclass
class LSTMConfig(NetworkConfig):
    name: str = "lstm"
    hidden_size: int = positive(128, high=65536)  # LSTM units
    num_layers: int = positive(1, high=64)  # stacked LSTM layers
    encoder: str = "nature"  # image observations: the conv stack before the LSTM (as network=cnn's)
    downsample: int = positive(
        1, high=1024
    )  # image observations: average-pool each frame by this factor first (as network=cnn's)


@NETWORKS.register("lstm", config=LSTMConfig)
class LSTMNetwork(Network):
    recurrent = True
    image_input = False  # takes vector observations,
    takes_images = True  # and images through a CNN encoder

    @staticmethod
    def build(
        cfg: LSTMConfig, obs_shape, out_features: int, out_key: str, in_key: str = "observation", dropout: float = 0.0
    ):
        modules = []
        lstm_in = in_key
        if len(obs_shape) == 3:
            encoder = make_encoder(cfg, obs_shape)
            modules.append(TensorDictModule(encoder, in_keys=[in_key], out_keys=[f"{out_key}_features"]))
            lstm_in, input_size = f"{out_key}_features", encoder.out_features
        else:
            input_size = math.prod(obs_shape)
            if len(obs_shape) > 1:
                modules.append(
                    TensorDictModule(nn.Flatten(-len(obs_shape)), in_keys=[in_key], out_keys=[f"{out_key}_features"])
                )
                lstm_in = f"{out_key}_features"
        h, c = f"{out_key}_h", f"{out_key}_c"
        headless = out_features == 0  # build_trunk: the LSTM's output is the network's
        modules.append(
            LSTMModule(
                input_size=input_size,
                hidden_size=cfg.hidden_size,
                num_layers=cfg.num_layers,
                in_keys=[lstm_in, h, c],
                out_keys=[out_key if headless else f"{out_key}_embed", ("next", h), ("next", c)],
            )
        )
        if headless:
            return TensorDictSequential(*modules)
        head = MLP(
            in_features=cfg.hidden_size,
            out_features=out_features,
            num_cells=list(cfg.hidden),
            activation_class=activation_class(cfg.activation),
            dropout=dropout or None,
        )
        modules.append(TensorDictModule(head, in_keys=[f"{out_key}_embed"], out_keys=[out_key]))
        return TensorDictSequential(*modules)
