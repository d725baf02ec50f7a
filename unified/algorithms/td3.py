"""TD3: DDPG with twin critics, target policy smoothing and delayed actor updates.

Fujimoto, van Hoof, Meger, "Addressing Function Approximation Error in Actor-Critic Methods", 2018.
TorchRL pieces: `TD3Loss` (the critic target is the smaller of two target critics, at a target
action perturbed by clipped Gaussian noise), `SoftUpdate`, `AdditiveGaussianModule` for exploration.
The actor and the target networks are updated once every `policy_delay` critic updates; the loop,
replay and optimisers are DDPG's (`OffPolicyActorCritic` in ddpg.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import TD3Loss

from unified.algorithms.base import ALGORITHMS
from unified.algorithms.ddpg import ActorCriticConfig, BoundCopies, OffPolicyActorCritic, stacked_q, td0_target, twin_critic_loss
from unified.config import at_least, positive, unit_interval
from unified.networks.critics import deterministic_action, make_deterministic_actor, make_qvalue


class FastTD3Loss(BoundCopies, TD3Loss):
    """TorchRL's TD3Loss (its parameters, targets, TD(0) settings, noise and checkpoint layout), with
    `actor_loss`, `value_loss` and `forward` written on plain tensors: the same losses, the same
    smoothing noise drawn, the same gradients (tested against TD3Loss's). Written by hand because
    TorchRL's runs the twin critics through vmap over tensordicts and swaps parameter sets in and
    out of the modules on every call: on Pendulum they were ~70% of an update (cProfile; whole
    updates: scripts/bench_updates.py --preset pendulum_td3). The networks are `BoundCopies`
    (ddpg.py): online and target actor, each critic's slice of the stacked online parameters, of
    the target buffers, and of the online parameters detached for the actor's loss."""

    def __init__(self, actor_network, qvalue_network, **kwargs):
        super().__init__(actor_network, qvalue_network, **kwargs)
        self._keep_templates(actor=actor_network, qvalue=qvalue_network)

    def _bound(self) -> dict:
        actor, target_actor = self.actor_network_params, self.target_actor_network_params
        online, target = self.qvalue_network_params, self.target_qvalue_network_params
        return self._bound_copies([actor, target_actor, online, target], lambda: {
            "actor": ("actor", actor), "target_actor": ("actor", target_actor), "critic": ("qvalue", online),
            "target_critic": ("qvalue", target), "frozen_critic": ("qvalue", online.detach())})

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """-Q1(s, a(s)), the critic's parameters detached (TD3Loss uses the first critic only)."""
        nets = self._bound()
        observation = tensordict["observation"].detach()
        q = nets["frozen_critic"][0].module(observation, deterministic_action(nets["actor"], observation))
        return -q.squeeze(-1).mean(), {}

    def value_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """Both critics towards r + gamma * min_i Q'_i(s', a'(s') + clipped noise), cut at terminal states."""
        nets = self._bound()
        observation, action = tensordict["observation"].detach(), tensordict["action"].detach()
        nxt = tensordict["next"]
        noise = (torch.randn_like(action) * self.policy_noise).clamp(-self.noise_clip, self.noise_clip)  # drawn first, as TD3Loss
        with torch.no_grad():
            next_observation = nxt["observation"]
            next_action = (deterministic_action(nets["target_actor"], next_observation) + noise).clamp(self.min_action, self.max_action)
            next_q = stacked_q(nets["target_critic"], next_observation, next_action).min(0)[0]
            target = td0_target(nxt, self.value_estimator.gamma, next_q).squeeze(-1)
        return twin_critic_loss(self, nets["critic"], observation, action, target), {}

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        loss_actor, _ = self.actor_loss(tensordict)
        loss_qvalue, _ = self.value_loss(tensordict)
        return TensorDict({"loss_actor": loss_actor, "loss_qvalue": loss_qvalue}, batch_size=[])


@dataclass
class TD3Config(ActorCriticConfig):
    name: str = "td3"
    lr: float = positive(1e-3)
    tau: float = unit_interval(0.005, low_open=True)
    batch_size: int = positive(256)
    critic_action_layer: int = at_least(0, 0)  # the paper's critic: observation and action concatenated at the input
    exploration_noise: float = at_least(0, 0.1)  # std of the Gaussian added to each collected action (action units)
    policy_noise: float = at_least(0, 0.2)  # std of the target policy smoothing noise (action units)
    noise_clip: float = at_least(0, 0.5)  # the smoothing noise is clipped to +-this
    policy_delay: int = positive(2)  # critic updates per actor and target update


@ALGORITHMS.register("td3", config=TD3Config)
class TD3(OffPolicyActorCritic):
    config_class = TD3Config
    LOSS_GROUPS = {"loss_actor": "actor", "loss_qvalue": "critic"}

    def __init__(self, cfg: TD3Config, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        self.actor = make_deterministic_actor(network_cfg, observation_shape, action_spec).to(device)
        critic = make_qvalue(network_cfg, observation_shape, action_spec, cfg.critic_action_layer).to(device)
        noise = AdditiveGaussianModule(action_spec, sigma_init=cfg.exploration_noise, sigma_end=cfg.exploration_noise,
                                       device=device)  # fixed sigma; projects the noisy action into the bounds
        self.collect_policy = TensorDictSequential(self.actor, noise)
        loss = FastTD3Loss(self.actor, critic, action_spec=action_spec, num_qvalue_nets=2, policy_noise=cfg.policy_noise,
                       noise_clip=cfg.noise_clip, loss_function=cfg.loss_function)
        self._setup(loss, {
            "actor": (loss.actor_network_params.values(True, True), cfg.lr, 0.0),
            "critic": (loss.qvalue_network_params.values(True, True), cfg.critic_lr, cfg.critic_weight_decay),
        })

    @property
    def policy_delay(self) -> int:
        return self.cfg.policy_delay

    def loss_terms(self, sample, update_actor: bool):
        if update_actor:
            return super().loss_terms(sample, update_actor)
        return {"loss_qvalue": self.loss.value_loss(sample)[0]}  # the actor loss is not computed at all
