"""TD3: DDPG with twin critics, target policy smoothing and delayed actor updates.

Fujimoto, van Hoof, Meger, "Addressing Function Approximation Error in Actor-Critic Methods", 2018.
TorchRL pieces: `TD3Loss` (the critic target is the smaller of two target critics, at a target
action perturbed by clipped Gaussian noise), `SoftUpdate`, `AdditiveGaussianModule` for exploration.
The actor and the target networks are updated once every `policy_delay` critic updates; the loop,
replay and optimisers are `OffPolicyActorCritic`'s (off_policy.py).
"""

from __future__ import annotations

from dataclasses import dataclass

from tensordict.nn import TensorDictSequential
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import TD3Loss

from unified.algorithms.base import ALGORITHMS
from unified.algorithms.off_policy import ActorCriticConfig, OffPolicyActorCritic
from unified.config.settings import at_least, positive, unit_interval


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
    def __init__(self, cfg: TD3Config, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        self.actor, critic = self._deterministic_actor(), self._critic()
        noise = AdditiveGaussianModule(
            action_spec, sigma_init=cfg.exploration_noise, sigma_end=cfg.exploration_noise, device=device
        )  # fixed sigma; projects the noisy action into the bounds
        self.collect_policy = TensorDictSequential(self.actor, noise)
        loss = TD3Loss(
            self.actor,
            critic,
            action_spec=action_spec,
            num_qvalue_nets=2,
            policy_noise=cfg.policy_noise,
            noise_clip=cfg.noise_clip,
            loss_function=cfg.loss_function,
        )
        self._setup(loss, loss.qvalue_network_params)

    @property
    def policy_delay(self) -> int:
        return self.cfg.policy_delay

    def loss_terms(self, sample, update_actor: bool):
        if update_actor:
            return super().loss_terms(sample, update_actor)
        return {"loss_qvalue": self.loss.value_loss(sample)[0]}  # the actor loss is not computed at all
