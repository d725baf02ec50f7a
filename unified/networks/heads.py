"""Policy and value heads on the registered networks, shared by the policy-gradient, actor-critic
and imitation algorithms (PPO, A2C, REINFORCE, SAC, BC, DAgger, GAIL).

  - `make_actor`: a Categorical policy over logits (discrete actions) or a TanhNormal within the
    action spec's bounds (continuous), as an `Actor`: a ProbabilisticActor whose parts have names;
  - `trunk_and_head` / `make_shared_actor_critic`: an actor and a V(s) critic on one `build_trunk`
    trunk, each with its own linear output layer (`algo.shared_network`);
"""

from __future__ import annotations

from typing import Optional

from tensordict.nn import (
    AddStateIndependentNormalScale,
    TensorDictModule,
    TensorDictModuleBase,
    TensorDictSequential,
)
from torch import nn
from torch.distributions import Categorical as CategoricalDist
from torchrl.modules import NormalParamExtractor, ProbabilisticActor, TanhNormal

from unified.common.specs import is_discrete, num_actions
from unified.networks.base import build_network, build_trunk


class TrunkAndHead(TensorDictSequential):
    """A `build_trunk` trunk (writing "trunk") followed by a linear output layer of its own (`head`)."""

    @property
    def trunk(self) -> TensorDictModuleBase:
        return self.module[0]

    @property
    def head(self) -> TensorDictModule:
        return self.module[1]


def trunk_and_head(trunk: TensorDictModule, out_features: int, out_key: str) -> TrunkAndHead:
    head = TensorDictModule(nn.Linear(trunk.out_features, out_features), in_keys=["trunk"], out_keys=[out_key])
    return TrunkAndHead(trunk, head)


class Actor(ProbabilisticActor):
    """`make_actor`'s policy: a ProbabilisticActor over `params_net`, its parts by name."""

    @property
    def discrete(self) -> bool:
        return list(self.dist_module.in_keys) == ["logits"]

    @property
    def params_net(self) -> TensorDictModuleBase:
        """Observation -> the distribution's parameters: "logits" (discrete), or "loc" and "scale" (continuous)."""
        return self.module[0]

    @property
    def network(self) -> TensorDictModuleBase:
        """The network itself: writes "logits" (discrete) or "actor_params" (continuous, split by `param_split`)."""
        return self.params_net if self.discrete else self.params_net.module[0]

    @property
    def param_split(self) -> Optional[TensorDictModule]:
        """Continuous: the NormalParamExtractor "actor_params" -> "loc", "scale"; discrete: None."""
        return None if self.discrete else self.params_net.module[1]

    @property
    def dist_module(self):
        """The probabilistic module: builds the distribution from the parameters and samples it."""
        return self.module[-1]


def make_actor(network_cfg, observation_shape, action_spec, trunk: Optional[TensorDictModule] = None) -> Actor:
    """Categorical policy over logits (discrete) or TanhNormal within the action bounds; on a
    `build_trunk` trunk plus its own linear layer if one is given."""
    n = num_actions(action_spec)

    def network(out_features: int, out_key: str):
        if trunk is None:
            return build_network(network_cfg, observation_shape, out_features, out_key)
        return trunk_and_head(trunk, out_features, out_key)

    if is_discrete(action_spec):
        net = network(n, "logits")
        return Actor(
            net, in_keys=["logits"], spec=action_spec, distribution_class=CategoricalDist, return_log_prob=True
        )
    log_std_init = network_cfg.get("log_std_init", None)
    if log_std_init is None:
        net = network(2 * n, "actor_params")
        split = TensorDictModule(NormalParamExtractor(), in_keys=["actor_params"], out_keys=["loc", "scale"])
    else:  # network.log_std_init: the network gives the mean; one learned log std per action dimension
        net = network(n, "actor_params")
        scale = AddStateIndependentNormalScale(n, scale_mapping="exp", init_value=float(log_std_init))
        split = TensorDictModule(scale, in_keys=["actor_params"], out_keys=["loc", "scale"])
    return Actor(
        TensorDictSequential(net, split),
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=True,
    )


def make_shared_actor_critic(network_cfg, observation_shape, action_spec, device):
    """`algo.shared_network`: an actor and a V(s) critic on one `build_trunk` trunk, each with its own
    linear layer; returns them and the critic's head alone, the critic to give a loss. ClipPPOLoss and
    ReinforceLoss run the actor before the critic on the same tensordict (torchrl 0.14), so that head
    reads the "trunk" the actor's pass wrote, gradient and all: the trunk runs once per loss call
    (tests/algorithms/test_algos_onpolicy.py checks losses and gradients against a critic re-running the trunk)."""
    trunk = build_trunk(network_cfg, observation_shape)
    actor = make_actor(network_cfg, observation_shape, action_spec, trunk).to(device)
    critic = trunk_and_head(trunk, 1, "state_value").to(device)  # V(s) from an observation (GAE, baselines)
    return actor, critic, critic.head
