"""SAC: a stochastic TanhNormal actor maximising return plus entropy, with twin Q critics.

Haarnoja et al., "Soft Actor-Critic Algorithms and Applications", 2018 (the version with a learned
temperature and no separate value network). TorchRL pieces: `SACLoss` (critic target: the smaller
of two target critics minus alpha * log-prob at a freshly sampled next action; alpha tuned so the
policy's entropy tracks -action_dim), `SoftUpdate` for the target critics. The actor is PPO's
continuous one (`make_actor`); exploration is its own sampling. The loop, replay and optimisers are
DDPG's (`OffPolicyActorCritic` in ddpg.py). The loss is `FastSACLoss`: SACLoss with its forward
on plain tensors (0.84x the update time on HalfCheetah, scripts/bench_updates.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import SACLoss
from torchrl.objectives.sac import compute_rsample_log_prob

from unified.algorithms.base import ALGORITHMS, num_actions
from unified.algorithms.ddpg import ActorCriticConfig, BoundCopies, OffPolicyActorCritic, stacked_q, td0_target, twin_critic_loss
from unified.algorithms.ppo import make_actor
from unified.config import at_least, positive, unit_interval
from unified.networks.critics import make_qvalue


class FastSACLoss(BoundCopies, SACLoss):
    """TorchRL's SACLoss (version 2: twin Q critics, no value network; its parameters, targets,
    TD(0) settings, alpha and checkpoint layout), with its forward written on plain tensors: the
    same three losses, the same samples drawn in the same order, the same gradients (tested against
    `SACLoss.forward`). Written by hand because TorchRL's forward runs the twin critics through
    vmap over tensordicts and swaps parameter sets in and out of the modules on every call
    (scripts/bench_updates.py --preset halfcheetah_sac times both; the critics are mlp-only, as DDPG's).

    The networks are `BoundCopies` (ddpg.py): the actor, each critic's slice of the stacked online
    parameters, of the target buffers, and of the online parameters detached for the actor's loss."""

    def __init__(self, actor_network, qvalue_network, **kwargs):
        super().__init__(actor_network, qvalue_network, **kwargs)
        if self._version != 2 or self.skip_done_states:
            raise ValueError("FastSACLoss computes SAC version 2 (no value network) without skip_done_states")
        self._keep_templates(actor=actor_network, qvalue=qvalue_network)

    def _bound(self) -> dict:
        online, target = self.qvalue_network_params, self.target_qvalue_network_params
        return self._bound_copies([self.actor_network_params, online, target], lambda: {
            "actor": ("actor", self.actor_network_params), "critic": ("qvalue", online),
            "target_critic": ("qvalue", target), "frozen_critic": ("qvalue", online.detach())})

    def _sample(self, actor, observation: torch.Tensor):
        """A reparameterised action and its log-prob, as the actor's get_dist and compute_rsample_log_prob."""
        loc, scale = actor.module[0].module[1].module(actor.module[0].module[0].module(observation))
        head = actor.module[-1]
        return compute_rsample_log_prob(head.distribution_class(loc=loc, scale=scale, **head.distribution_kwargs))

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        nets = self._bound()
        observation, action = tensordict["observation"].detach(), tensordict["action"].detach()
        nxt = tensordict["next"]
        alpha = self._alpha
        with torch.no_grad():  # the soft TD(0) target: min over the target critics at a fresh next action
            next_action, next_log_prob = self._sample(nets["actor"], nxt["observation"])
            next_q = stacked_q(nets["target_critic"], nxt["observation"], next_action)
            next_value = (next_q - alpha * next_log_prob.unsqueeze(-1)).min(0)[0]
            target = td0_target(nxt, self.value_estimator.gamma, next_value).squeeze(-1)
        loss_qvalue = twin_critic_loss(self, nets["critic"], observation, action, target)
        new_action, log_prob = self._sample(nets["actor"], observation)
        # the actor's loss reaches the critics only through detached parameters
        min_q = stacked_q(nets["frozen_critic"], observation, new_action).min(0)[0].squeeze(-1)
        loss_actor = (alpha * log_prob - min_q).mean()
        loss_alpha = self._alpha_loss(log_prob.detach()).mean()
        return TensorDict({"loss_actor": loss_actor, "loss_qvalue": loss_qvalue, "loss_alpha": loss_alpha,
                           "alpha": alpha, "entropy": -log_prob.detach().mean()}, batch_size=[])


@dataclass
class SACConfig(ActorCriticConfig):
    name: str = "sac"
    lr: float = positive(3e-4)
    critic_lr: float = positive(3e-4)
    tau: float = unit_interval(0.005, low_open=True)
    batch_size: int = positive(256)
    critic_action_layer: int = at_least(0, 0)  # the paper's critic: observation and action concatenated at the input
    alpha_init: float = positive(1.0)  # initial entropy temperature
    alpha_lr: float = positive(3e-4)  # Adam learning rate of log(alpha)


@ALGORITHMS.register("sac", config=SACConfig)
class SAC(OffPolicyActorCritic):
    config_class = SACConfig
    LOSS_GROUPS = {"loss_actor": "actor", "loss_qvalue": "critic", "loss_alpha": "alpha"}

    def __init__(self, cfg: SACConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        self.actor = make_actor(network_cfg, observation_shape, action_spec).to(device)
        critic = make_qvalue(network_cfg, observation_shape, action_spec, cfg.critic_action_layer).to(device)
        self.collect_policy = self.actor
        loss = FastSACLoss(self.actor, critic, num_qvalue_nets=2, alpha_init=cfg.alpha_init, action_spec=action_spec,
                       target_entropy=-float(num_actions(action_spec)), loss_function=cfg.loss_function)
        self._setup(loss, {
            "actor": (loss.actor_network_params.values(True, True), cfg.lr, 0.0),
            "critic": (loss.qvalue_network_params.values(True, True), cfg.critic_lr, cfg.critic_weight_decay),
            "alpha": ([loss.log_alpha], cfg.alpha_lr, 0.0),
        })

    def update(self, batch, replay_buffer):
        logs = super().update(batch, replay_buffer)
        if logs:
            logs["alpha"] = float(self.loss.log_alpha.detach().exp())
        return logs
