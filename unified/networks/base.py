"""The network registry, the config fields every network kind shares, and the builders that dispatch on it.

A network kind is a `Network` subclass with `build(cfg, obs_shape, out_features, out_key, ...)`
returning a TensorDict module that reads "observation" and writes `out_key`, two capability
flags (`recurrent`, `image_input`) that algorithms accept or refuse (unified.algorithms.base), and
the observations it can take (`image_input`: images only; `takes_images`: images as well as vectors;
neither: vectors only). A kind that `chooses` (network=auto) stands for a concrete one picked from
the observations: `resolve_network` turns its config into the chosen network's, before anything
is built (the run's config.yaml then names the real network). Shapes come from the env's specs at
build time, never from yaml.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar, Optional

import torch
from omegaconf import MISSING, DictConfig, OmegaConf
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn

from unified.common.errors import UserError
from unified.common.registry import Registry
from unified.config.settings import between, positive

NETWORKS: Registry[type] = Registry("network")

ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU}


@dataclass
class NetworkConfig:
    name: str = MISSING  # the option's name (a key of NETWORKS)
    hidden: list[int] = positive(factory=lambda: [64, 64], high=65536)  # widths of the fully connected layers
    activation: str = "tanh"  # tanh | relu | elu
    # continuous policies: None, the scale is an output of the network; a number, one learned log std per action
    # dimension, the same in every state, starting there (SB3's log_std_init)
    log_std_init: Optional[float] = between(-20, 2, None, example=-2.0)


class Network:
    """A network kind: its capabilities, and `build` (a staticmethod, as `build_network` calls it)."""

    recurrent: ClassVar[bool] = False  # keeps a state from step to step (algorithms must learn on sequences)
    image_input: ClassVar[bool] = False  # needs image observations [C, H, W] (takes no vectors)
    takes_images: ClassVar[bool] = (
        False  # also takes image observations [C, H, W] besides vectors (e.g. through an encoder)
    )
    chooses: ClassVar[bool] = (
        False  # stands for a concrete network picked from the observations (`choose`): network=auto
    )

    takes_dicts: ClassVar[bool] = False  # reads dict observations {key: shape}, one encoder per key (network=dict)

    @classmethod
    def takes(cls, obs_shape) -> bool:
        """Whether this kind can read observations of `obs_shape` (one env's, no batch dims)."""
        if cls.chooses:
            return True
        if is_dict_shape(obs_shape):
            return cls.takes_dicts
        if cls.takes_dicts:
            return False
        return (cls.image_input or cls.takes_images) if is_image_shape(obs_shape) else not cls.image_input

    @classmethod
    def choose(cls, obs_shape) -> Optional[str]:
        """The registered network to use for observations of `obs_shape`; None: this one (a concrete kind)."""
        return None

    # Each kind defines `build(cfg, obs_shape, out_features, out_key, in_key="observation", dropout=0.0)
    # -> TensorDictModule` as a staticmethod; a class without one is refused when it is defined.
    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if not callable(getattr(cls, "build", None)):
            raise TypeError(f"network kind {cls.__name__} defines no build(cfg, obs_shape, out_features, out_key, ...)")


def is_dict_shape(obs_shape) -> bool:
    """Dict observations: {key: one env's shape of that key} (unified.envs.base.observation_shape)."""
    return isinstance(obs_shape, Mapping)


def is_image_shape(obs_shape) -> bool:
    """Image observations [C, H, W] (unified.envs.base.is_pixel_env's test, on one env's shape)."""
    return not is_dict_shape(obs_shape) and len(tuple(obs_shape)) == 3


def input_keys(obs_shape) -> list[str]:
    """The tensordict keys a network on `obs_shape` reads: a dict observation's keys in order, else "observation"."""
    return list(obs_shape) if is_dict_shape(obs_shape) else ["observation"]


def shape_label(obs_shape):
    """`obs_shape` as plain data for meta.json and messages: a list, or {key: list} for dict observations."""
    if is_dict_shape(obs_shape):
        return {key: list(shape) for key, shape in obs_shape.items()}
    return list(obs_shape)


def flat_features(obs_shape) -> int:
    """Numbers in one observation (every key's, for dict observations)."""
    shapes = obs_shape.values() if is_dict_shape(obs_shape) else [obs_shape]
    return sum(math.prod(shape) for shape in shapes)


def describe_observations(obs_shape) -> str:
    if is_dict_shape(obs_shape):
        return f"dict observations {shape_label(obs_shape)}"
    return f"{'image' if is_image_shape(obs_shape) else 'vector'} observations {list(obs_shape)}"


class ConcatInputs(nn.Module):
    """`inner` on its inputs (one per observation key, each [..., features]) joined along the last axis."""

    def __init__(self, inner: nn.Module):
        super().__init__()
        self.inner = inner

    def forward(self, *inputs):
        return self.inner(torch.cat(inputs, dim=-1) if len(inputs) > 1 else inputs[0])


class Then(nn.Module):
    """`after(first(*inputs))`: nn.Sequential for a first module that takes several inputs (one per key)."""

    def __init__(self, first: nn.Module, after: nn.Module):
        super().__init__()
        self.first, self.after = first, after

    def forward(self, *inputs):
        return self.after(self.first(*inputs))


def resolve_network(cfg, obs_shape):
    """`cfg` itself for a concrete network kind; for one that chooses (network=auto) the config of the
    network it picks for `obs_shape`: that network's schema defaults, with each value `cfg` sets (the
    chooser's fields are None unless given: network.hidden=[256], ...) that the chosen schema has."""
    entry = NETWORKS[cfg.name]
    chosen = entry.target.choose(obs_shape if is_dict_shape(obs_shape) else tuple(obs_shape))
    if chosen is None:
        return cfg
    resolved = OmegaConf.structured(NETWORKS[chosen].config)
    given = cfg if isinstance(cfg, DictConfig) else OmegaConf.structured(cfg)
    for key in resolved:
        if key != "name" and key in given and given[key] is not None:
            resolved[key] = OmegaConf.to_container(given[key]) if OmegaConf.is_config(given[key]) else given[key]
    return resolved


def activation_class(name: str) -> type[nn.Module]:
    if name not in ACTIVATIONS:
        raise UserError(f"unknown network.activation {name!r}; choose one of: {', '.join(ACTIVATIONS)}")
    return ACTIVATIONS[name]


def hidden_layers(cfg, in_features: int, out_features: int, dropout: float = 0.0) -> nn.Module:
    """TorchRL's MLP of the config's `hidden` widths and `activation`, from `in_features` to `out_features`."""
    from torchrl.modules import MLP

    return MLP(
        in_features=in_features,
        out_features=out_features,
        num_cells=list(cfg.hidden),
        activation_class=activation_class(cfg.activation),
        dropout=dropout or None,
    )


def build_network(cfg: NetworkConfig, obs_shape, out_features: int, out_key: str, dropout: float = 0.0):
    """A TensorDict module reading "observation" and writing `out_key` ([..., out_features]), of stock modules."""
    cfg = resolve_network(cfg, obs_shape)  # network=auto: the network it picks for these observations
    shape = obs_shape if is_dict_shape(obs_shape) else tuple(obs_shape)
    return NETWORKS[cfg.name].target.build(cfg, shape, out_features, out_key, dropout=dropout)


def is_recurrent(cfg: NetworkConfig) -> bool:
    return NETWORKS[cfg.name].target.recurrent


def build_trunk(cfg: NetworkConfig, obs_shape) -> TensorDictModule:
    """The network of `cfg` without its output layer, for heads to share (an actor's and a
    critic's): reads "observation" (and an LSTM's state), writes "trunk", [..., trunk.out_features]:
    the last hidden layer's activations, or for an LSTM without hidden layers after it its output."""
    cfg = resolve_network(cfg, obs_shape)
    hidden = list(cfg.hidden)
    trunk_cfg = copy.deepcopy(cfg)
    trunk_cfg.hidden = hidden[:-1]
    if hidden:
        net = build_network(trunk_cfg, obs_shape, hidden[-1], "trunk")
        act = activation_class(cfg.activation)()
        if isinstance(net, TensorDictSequential):  # an LSTM's stack of modules
            trunk = TensorDictSequential(net, TensorDictModule(act, in_keys=["trunk"], out_keys=["trunk"]))
        elif len(net.in_keys) > 1:  # dict observations: one input per key
            trunk = TensorDictModule(Then(net.module, act), in_keys=list(net.in_keys), out_keys=["trunk"])
        else:
            trunk = TensorDictModule(nn.Sequential(net.module, act), in_keys=list(net.in_keys), out_keys=["trunk"])
        trunk.out_features = hidden[-1]
    elif is_recurrent(cfg):
        trunk = build_network(trunk_cfg, obs_shape, 0, "trunk")  # 0: no output layer (LSTMNetwork)
        trunk.out_features = cfg.hidden_size
    else:
        raise UserError("algo.shared_network=true needs at least one hidden layer to share (network.hidden is empty)")
    return trunk
