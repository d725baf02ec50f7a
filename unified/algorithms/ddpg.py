"""DDPG: a deterministic actor trained through a learned Q-critic, with target copies of both.

Lillicrap et al., "Continuous control with deep reinforcement learning", 2015; thesis 2.2, 3.3
(Algorithm 4) and 4.4/4.5. TorchRL pieces: `DDPGLoss` (TD(0) critic target from the target actor
and critic), `SoftUpdate` (target <- (1 - tau) target + tau online after every gradient step),
`OrnsteinUhlenbeckProcessModule` (temporally correlated exploration noise, restarted with every
episode), a `TensorDictReplayBuffer`. As in the thesis: the critic's optimiser alone carries an L2
weight decay, and the action joins the critic at its second hidden layer. The replay, optimisers and update loop
are `OffPolicyActorCritic`'s (off_policy.py), shared with TD3 and SAC.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.data import Unbounded
from torchrl.envs import TensorDictPrimer
from torchrl.modules import OrnsteinUhlenbeckProcessModule
from torchrl.objectives import DDPGLoss

from unified.algorithms.base import ALGORITHMS
from unified.algorithms.off_policy import ActorCriticConfig, OffPolicyActorCritic
from unified.config.settings import at_least, positive


class EpisodicOUNoise(OrnsteinUhlenbeckProcessModule):
    """TorchRL's Ornstein-Uhlenbeck noise, restarted at every episode start.

    The module keeps the process in the tensordict ("_ou_prev_noise", "_ou_steps") and zeroes it
    wherever "is_init" is True. Both need env transforms, which the experiment adds for whatever
    `get_primers_from_module` finds on the policy (unified.envs.base.with_policy_transforms, the
    mechanism an LSTM's hidden state uses): `InitTracker`, which sets "is_init" on each env's first
    step after a reset (the partial resets of a vector env included), and the primer made here,
    which declares the process as env state: zero after every reset, and present from the first
    step on (also after the random-action warm-up, which does not run this module).
    """

    def __init__(self, spec, **kwargs):
        super().__init__(spec, safe=False, **kwargs)  # forward clamps to the spec itself (the safe hook's job)
        space = getattr(self.spec[self.ou.key], "space", None)
        self._bounds = (space.low, space.high) if space is not None else None

    def _clamp(self, action: torch.Tensor) -> torch.Tensor:
        return action if self._bounds is None else torch.clamp(action, *self._bounds)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """TorchRL's OU step, then the clamp to the action spec (its safe hook's job: `safe=False` above)."""
        tensordict = super().forward(tensordict)
        return tensordict.set(self.ou.key, self._clamp(tensordict.get(self.ou.key)))

    def make_tensordict_primer(self) -> TensorDictPrimer:
        action = self.spec[self.ou.key]
        return TensorDictPrimer(
            {
                self.ou.noise_key: Unbounded(action.shape, device=action.device),
                self.ou.steps_key: Unbounded((), dtype=torch.int64, device=action.device),
            },
            expand_specs=True,  # the env's batch dims are added in front
        )


@dataclass
class DDPGConfig(ActorCriticConfig):
    name: str = "ddpg"
    critic_weight_decay: float = at_least(0, 1e-2)  # L2 weight decay on the critic (Lillicrap et al.; thesis 2.2)
    ou_theta: float = at_least(0, 0.15)  # OU mean reversion rate: noise -= theta * noise * dt each step
    ou_sigma: float = at_least(0, 0.2)  # OU noise scale (action units): noise += sigma * sqrt(dt) * N(0, 1) each step
    ou_dt: float = positive(1.0)  # OU time step (TorchRL's default 0.01 makes a near random walk, slow to grow)


@ALGORITHMS.register("ddpg", config=DDPGConfig)
class DDPG(OffPolicyActorCritic):
    LOSS_GROUPS = {"loss_actor": "actor", "loss_value": "critic"}  # DDPGLoss's name for the critic's term

    def __init__(self, cfg: DDPGConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        self.actor, critic = self._deterministic_actor(), self._critic()
        self.noise = EpisodicOUNoise(
            action_spec, eps_init=1.0, eps_end=1.0, theta=cfg.ou_theta, sigma=cfg.ou_sigma, dt=cfg.ou_dt, device=device
        )  # eps fixed at 1: no annealing
        self.collect_policy = TensorDictSequential(self.actor, self.noise)
        loss = DDPGLoss(self.actor, critic, delay_actor=True, delay_value=True, loss_function=cfg.loss_function)
        self._setup(loss, loss.value_network_params)
