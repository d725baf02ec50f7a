"""SAC: a stochastic TanhNormal actor maximising return plus entropy, with twin Q critics.

Haarnoja et al., "Soft Actor-Critic Algorithms and Applications", 2018 (the version with a learned
temperature and no separate value network). TorchRL pieces: `SACLoss` (critic target: the smaller
of two target critics minus alpha * log-prob at a freshly sampled next action; alpha tuned so the
policy's entropy tracks -action_dim), `SoftUpdate` for the target critics. The actor is PPO's
continuous one (`make_actor`); exploration is its own sampling. The loop, replay and optimisers are
DDPG's (`OffPolicyActorCritic` in ddpg.py).
"""

from __future__ import annotations

from dataclasses import dataclass

from torchrl.objectives import SACLoss

from unified.algorithms.base import ALGORITHMS, num_actions
from unified.algorithms.ddpg import ActorCriticConfig, OffPolicyActorCritic
from unified.algorithms.ppo import make_actor
from unified.networks.critics import make_qvalue


@dataclass
class SACConfig(ActorCriticConfig):
    name: str = "sac"
    lr: float = 3e-4
    critic_lr: float = 3e-4
    tau: float = 0.005
    batch_size: int = 256
    critic_action_layer: int = 0  # the paper's critic: observation and action concatenated at the input
    alpha_init: float = 1.0  # initial entropy temperature
    alpha_lr: float = 3e-4  # Adam learning rate of log(alpha)


@ALGORITHMS.register("sac", config=SACConfig)
class SAC(OffPolicyActorCritic):
    config_class = SACConfig
    LOSS_GROUPS = {"loss_actor": "actor", "loss_qvalue": "critic", "loss_alpha": "alpha"}

    def __init__(self, cfg: SACConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        self.actor = make_actor(network_cfg, observation_shape, action_spec).to(device)
        critic = make_qvalue(network_cfg, observation_shape, action_spec, cfg.critic_action_layer).to(device)
        self.collect_policy = self.actor
        loss = SACLoss(self.actor, critic, num_qvalue_nets=2, alpha_init=cfg.alpha_init, action_spec=action_spec,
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
