"""Actor and critic builders for the continuous-control actor-critics (DDPG, TD3, SAC).

Not a `network=` option: these read the MLP fields of the chosen network config (`hidden`,
`activation`) and build the two pieces an off-policy actor-critic needs on vector observations:
  - `make_qvalue`: Q(s, a), the observation through the first layer and the action joined at a
    later one (Lillicrap et al. 2015 and thesis 4.4: "concatenation of actions in the second
    hidden layer of the Critic"); `action_layer=0` concatenates both at the input instead;
  - `make_deterministic_actor`: a(s) squashed by tanh into the action spec's bounds.
Both start their output layer from U(-3e-3, 3e-3) (Lillicrap et al. 2015), so the first actions
are near the middle of the range and the first Q-values near zero.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import TensorSpec
from torchrl.modules import MLP, TanhModule, ValueOperator

from unified.common.errors import UserError
from unified.networks.base import (
    ConcatInputs,
    NetworkConfig,
    activation_class,
    input_keys,
    is_dict_shape,
    resolve_network,
    shape_label,
)

FINAL_INIT = 3e-3  # output-layer weights and biases start in U(-FINAL_INIT, FINAL_INIT)


def init_final_layer(layer: nn.Linear, bound: float = FINAL_INIT) -> nn.Linear:
    nn.init.uniform_(layer.weight, -bound, bound)
    nn.init.uniform_(layer.bias, -bound, bound)
    return layer


def _flat_size(obs_shape) -> int:
    """Features of a vector observation, or of a dict of vectors joined (their keys concatenated in order)."""
    shapes = obs_shape.values() if is_dict_shape(obs_shape) else [obs_shape]
    if any(len(shape) != 1 for shape in shapes):
        raise UserError(
            f"the actor-critic networks take vector observations, got shape {shape_label(obs_shape)}; "
            "image keys need a CNN: pick algo=ppo or another env"
        )
    return sum(int(shape[0]) for shape in shapes)


class QCritic(nn.Module):
    """Q(observation, action): hidden layers `hidden`; the action joins the input of hidden layer
    `action_layer` (0: the input layer itself, 1: the second hidden layer as in the thesis)."""

    def __init__(
        self,
        obs_features: int,
        action_features: int,
        hidden: list[int],
        activation: type[nn.Module],
        action_layer: int = 1,
    ):
        super().__init__()
        if not 0 <= action_layer < len(hidden):
            raise UserError(
                f"algo.critic_action_layer={action_layer} must index one of the {len(hidden)} "
                "hidden layers of network.hidden"
            )
        self.action_layer = action_layer
        layers, width = [], obs_features
        for i, out in enumerate(hidden):
            width += action_features if i == action_layer else 0
            layers.append(nn.Sequential(nn.Linear(width, out), activation()))
            width = out
        self.hidden = nn.ModuleList(layers)
        self.out = init_final_layer(nn.Linear(width, 1))

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        """Q(observation, action); dict observations come as one input per key before the action, joined here."""
        *observations, action = inputs
        x = observations[0] if len(observations) == 1 else torch.cat(observations, dim=-1)
        for i, layer in enumerate(self.hidden):
            if i == self.action_layer:
                x = torch.cat([x, action], dim=-1)
            x = layer(x)
        return self.out(x)


def make_qvalue(network_cfg: NetworkConfig, obs_shape, action_spec: TensorSpec, action_layer: int = 1) -> ValueOperator:
    """Q(s, a) as TorchRL's losses expect it: reads "observation" and "action", writes "state_action_value"."""
    network_cfg = resolve_network(
        network_cfg, obs_shape
    )  # network=auto: the network it picks (its layers and activation)
    critic = QCritic(
        _flat_size(obs_shape),
        int(action_spec.shape[-1]),
        list(network_cfg.hidden),
        activation_class(network_cfg.activation),
        action_layer,
    )
    return ValueOperator(critic, in_keys=[*input_keys(obs_shape), "action"], out_keys=["state_action_value"])


def make_deterministic_actor(network_cfg: NetworkConfig, obs_shape, action_spec: TensorSpec) -> TensorDictSequential:
    """a(s) = low + (high - low) * (tanh(f(s)) + 1) / 2: always inside the action spec's bounds."""
    network_cfg = resolve_network(network_cfg, obs_shape)
    mlp = MLP(
        in_features=_flat_size(obs_shape),
        out_features=int(action_spec.shape[-1]),
        num_cells=list(network_cfg.hidden),
        activation_class=activation_class(network_cfg.activation),
    )
    init_final_layer(mlp[-1])
    keys = input_keys(obs_shape)
    net = ConcatInputs(mlp) if len(keys) > 1 else mlp  # dict observations: the keys joined in order
    return TensorDictSequential(
        TensorDictModule(net, in_keys=keys, out_keys=["action_preactivation"]),
        TanhModule(in_keys=["action_preactivation"], out_keys=["action"], spec=action_spec),
    )


def deterministic_action(actor: TensorDictSequential, observation: torch.Tensor) -> torch.Tensor:
    """What `make_deterministic_actor`'s module writes as "action", computed on a plain tensor (no
    tensordict in between): its MLP, then TanhModule's squash into the bounds."""
    return squash_action(actor[1], actor[0].module(observation))


def squash_action(squash, preactivation: torch.Tensor) -> torch.Tensor:
    """TanhModule's squash of `preactivation` into its bounds, on a plain tensor."""
    action = preactivation.tanh()
    if squash.clamp:
        eps = torch.finfo(action.dtype).resolution
        action = action.clamp(-1 + eps, 1 - eps)
    if squash.non_trivial:
        action = squash.action_low + (squash.action_high - squash.action_low) * (action + 1) / 2
    return action
