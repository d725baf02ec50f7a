"""What the off-policy actor-critics (DDPG, TD3, SAC) share: their config fields and their loop.

`ActorCriticConfig`: the fields all three have (replay, two learning rates, soft target updates,
the critic's shape and loss). `OffPolicyActorCritic`: the experiment's replay buffer, one Adam
optimiser per network, the update loop and the soft target update after each actor update (TorchRL's SoftUpdate).
Each subclass builds its TorchRL loss and calls `_setup`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Optional

import torch
from tensordict import TensorDictBase
from torchrl.objectives import LossModule, SoftUpdate, ValueEstimators

from unified.algorithms.base import AlgoConfig, Algorithm
from unified.algorithms.her import HerStrategy
from unified.config.settings import at_least, positive, unit_interval
from unified.networks.critics import make_deterministic_actor, make_qvalue


@dataclass
class ActorCriticConfig(AlgoConfig):
    """Fields every off-policy actor-critic here shares (defaults: the thesis's DDPG, 4.4/4.5,
    and Lillicrap et al.'s tau, which the thesis does not give)."""

    lr: float = positive(1e-4)  # actor Adam learning rate
    critic_lr: float = positive(1e-3)  # critic Adam learning rate
    max_grad_norm: float = at_least(0, 0.0)  # gradient-norm clip, per network; 0 disables
    steps_per_batch: int = positive(1)  # env steps per env between learning phases
    updates_per_batch: int = positive(1)  # gradient steps after each collected batch
    batch_size: int = positive(128)  # transitions per gradient step
    buffer_size: int = positive(100_000)  # replay buffer capacity (transitions)
    learning_starts: int = at_least(0, 1_000)  # frames of uniformly random actions before learning starts
    tau: float = unit_interval(0.001, low_open=True)  # soft target update rate: target <- (1 - tau) target + tau online
    critic_weight_decay: float = at_least(
        0, 0.0
    )  # L2 penalty on the critic's parameters (Adam weight_decay, its optimiser only)
    critic_action_layer: int = at_least(
        0, 1
    )  # hidden layer whose input the action joins (0: with the observation; 1: thesis)
    loss_function: str = "l2"  # critic regression loss: l2 | smooth_l1
    her: bool = False  # hindsight experience replay (goal envs: unified/algorithms/her.py)
    her_k: int = positive(4)  # HER: relabelled goals per real one (k / (k + 1) of each batch relabelled)
    her_strategy: HerStrategy = HerStrategy.future  # HER's goals: future | final | episode | random


class OffPolicyActorCritic(Algorithm):
    """Replay, one Adam optimiser per network, and the update loop of DDPG, TD3 and SAC.

    A subclass builds its TorchRL loss and calls `_setup`; `LOSS_GROUPS` maps each loss term to
    the optimiser it trains. The terms only ever reach their own network (TorchRL detaches the
    critic inside the actor loss and the actors inside the critic target), so one backward pass
    through their sum gives every network its own gradient.
    """

    # vector observations only (network=mlp): the critic joins the action inside its MLP
    accepts_recurrent: ClassVar[bool] = False
    accepts_image_input: ClassVar[bool] = False
    # loss term -> optimiser name (TorchRL's TD3Loss and SACLoss name the critic's term loss_qvalue)
    LOSS_GROUPS: ClassVar[dict[str, str]] = {"loss_actor": "actor", "loss_qvalue": "critic"}

    @staticmethod
    def on_policy() -> bool:
        return False

    @staticmethod
    def supports_discrete() -> bool:
        return False  # deterministic / reparameterised actions need a continuous action space

    def _critic(self):
        """Q(s, a): the network config's MLP on the observation, the action joining at `critic_action_layer`."""
        return make_qvalue(self.network_cfg, self.observation_shape, self.action_spec, self.cfg.critic_action_layer).to(
            self.device
        )

    def _deterministic_actor(self):
        """a(s) within the action bounds (DDPG's and TD3's)."""
        return make_deterministic_actor(self.network_cfg, self.observation_shape, self.action_spec).to(self.device)

    def _setup(
        self, loss: LossModule, critic_params, extra: Optional[dict[str, tuple[list, float, float]]] = None
    ) -> None:
        """Two optimisers, the actor's (algo.lr) and the critic's (critic_lr, critic_weight_decay: `critic_params`,
        the loss's critic parameter set), and `extra` ones: optimiser name -> (parameters, learning rate,
        weight decay)."""
        cfg = self.cfg
        groups = {
            "actor": (loss.actor_network_params.values(True, True), cfg.lr, 0.0),
            "critic": (critic_params.values(True, True), cfg.critic_lr, cfg.critic_weight_decay),
            **(extra or {}),
        }
        self.loss = loss.to(self.device)
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=self.cfg.gamma)
        self.target_updater = SoftUpdate(self.loss, tau=self.cfg.tau)
        self.params = {name: list(params) for name, (params, _, _) in groups.items()}
        self._optimizers = {
            name: torch.optim.Adam(self.params[name], lr=lr, weight_decay=wd, fused=True)
            for name, (_, lr, wd) in groups.items()
        }
        self.gradient_steps = 0

    @property
    def policy_delay(self) -> int:
        """Gradient steps per actor (and target) update; TD3 delays them."""
        return 1

    def loss_terms(self, sample: TensorDictBase, update_actor: bool) -> dict[str, torch.Tensor]:
        """The loss terms of one minibatch, by name (keys of LOSS_GROUPS); `update_actor` is False
        on the steps where a delayed actor is left alone (TD3)."""
        out = self.loss(sample)
        return {key: out[key] for key in self.LOSS_GROUPS}

    def modules(self):
        return {"loss": self.loss}  # the online and target networks (and SAC's alpha)

    def optimizers(self):
        return dict(self._optimizers)

    def extra_state(self):
        return {"frames_seen": self.frames_seen, "gradient_steps": self.gradient_steps}

    def load_extra_state(self, state):
        self.frames_seen = state["frames_seen"]
        self.gradient_steps = state["gradient_steps"]

    def update(self, batch: TensorDictBase, replay_buffer) -> dict[str, float]:
        cfg = self.cfg
        if not self.store_batch(batch, replay_buffer):
            return {}
        sums: dict[str, float] = {}
        counts: dict[str, int] = {}
        for _ in range(cfg.updates_per_batch):
            update_actor = self.gradient_steps % self.policy_delay == 0
            terms = self.loss_terms(replay_buffer.sample(cfg.batch_size), update_actor)
            self._gradient_step(terms)
            self.gradient_steps += 1
            if update_actor:
                self.target_updater.step()
            for key, value in terms.items():
                sums[key] = sums.get(key, 0.0) + float(value.detach())
                counts[key] = counts.get(key, 0) + 1
        return {key: sums[key] / counts[key] for key in sums}

    def _gradient_step(self, terms: dict[str, torch.Tensor]) -> None:
        for optimizer in self._optimizers.values():
            optimizer.zero_grad(set_to_none=True)
        sum(terms.values()).backward()
        for name in dict.fromkeys(self.LOSS_GROUPS[key] for key in terms):
            if self.cfg.max_grad_norm > 0:
                torch.nn.utils.clip_grad_norm_(self.params[name], self.cfg.max_grad_norm)
            self._optimizers[name].step()
