"""SAC: a stochastic TanhNormal actor maximising return plus entropy, with twin Q critics.

Haarnoja et al., "Soft Actor-Critic Algorithms and Applications", 2018 (the version with a learned
temperature and no separate value network). TorchRL pieces: `SACLoss` (critic target: the smaller
of two target critics minus alpha * log-prob at a freshly sampled next action; alpha tuned so the
policy's entropy tracks -action_dim), `SoftUpdate` for the target critics. The actor is the
policy-gradient algorithms' continuous one (unified.networks.heads.make_actor); exploration is its
own sampling. The loop, replay and optimisers are `OffPolicyActorCritic`'s (off_policy.py).
"""

from __future__ import annotations

from dataclasses import dataclass

from torchrl.objectives import SACLoss

from unified.algorithms.base import ALGORITHMS
from unified.algorithms.off_policy import ActorCriticConfig, OffPolicyActorCritic
from unified.common.specs import num_actions
from unified.config.settings import at_least, positive, unit_interval
from unified.networks.heads import make_actor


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
    LOSS_GROUPS = {"loss_actor": "actor", "loss_qvalue": "critic", "loss_alpha": "alpha"}

    def __init__(self, cfg: SACConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        self.actor = make_actor(network_cfg, observation_shape, action_spec).to(device)
        critic = self._critic()
        self.collect_policy = self.actor  # acts; the loss trains self.actor
        loss = SACLoss(
            self.actor,
            critic,
            num_qvalue_nets=2,
            alpha_init=cfg.alpha_init,
            action_spec=action_spec,
            target_entropy=-float(num_actions(action_spec)),
            loss_function=cfg.loss_function,
        )
        self._setup(loss, loss.qvalue_network_params, {"alpha": ([loss.log_alpha], cfg.alpha_lr, 0.0)})

    def update(self, batch, replay_buffer):
        logs = super().update(batch, replay_buffer)
        if logs:
            logs["alpha"] = float(self.loss.log_alpha.detach().exp())
        return logs
