"""DDPG: a deterministic actor trained through a learned Q-critic, with target copies of both.

Lillicrap et al., "Continuous control with deep reinforcement learning", 2015; thesis 2.2, 3.3
(Algorithm 4) and 4.4/4.5. TorchRL pieces: `DDPGLoss` (TD(0) critic target from the target actor
and critic), `SoftUpdate` (target <- (1 - tau) target + tau online after every gradient step),
`OrnsteinUhlenbeckProcessModule` (temporally correlated exploration noise, restarted with every
episode), a `TensorDictReplayBuffer`. As in the thesis: the critic's optimiser alone carries an L2
weight decay, and the action joins the critic at its second hidden layer.

This file also holds what DDPG, TD3 (td3.py) and SAC (sac.py) share: `ActorCriticConfig` and
`OffPolicyActorCritic` (replay, optimisers, the update loop, soft target updates).
"""

from __future__ import annotations

from copy import deepcopy
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.data import Unbounded
from torchrl.envs import TensorDictPrimer
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import OrnsteinUhlenbeckProcessModule
from torchrl.objectives import DDPGLoss, LossModule, ValueEstimators
from torchrl.objectives.utils import distance_loss

from unified.algorithms.base import ALGORITHMS, AlgoConfig, Algorithm, ForeachSoftUpdate
from unified.config import at_least, positive, unit_interval
from unified.networks.critics import deterministic_action, make_deterministic_actor, make_qvalue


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
    critic_weight_decay: float = at_least(0, 0.0)  # L2 penalty on the critic's parameters (Adam weight_decay, its optimiser only)
    critic_action_layer: int = at_least(0, 1)  # hidden layer whose input the action joins (0: with the observation; 1: thesis)
    loss_function: str = "l2"  # critic regression loss: l2 | smooth_l1


class OffPolicyActorCritic(Algorithm):
    """Replay, one Adam optimiser per network, and the update loop of DDPG, TD3 and SAC.

    A subclass builds its TorchRL loss and calls `_setup`; `LOSS_GROUPS` maps each loss term to
    the optimiser it trains. The terms only ever reach their own network (TorchRL detaches the
    critic inside the actor loss and the actors inside the critic target), so one backward pass
    through their sum gives every network its own gradient.
    """

    networks = ("mlp",)  # vector observations only: the critic joins the action inside the MLP
    LOSS_GROUPS: ClassVar[dict[str, str]]  # loss term -> optimiser name

    @staticmethod
    def on_policy() -> bool:
        return False

    @staticmethod
    def supports_discrete() -> bool:
        return False  # deterministic / reparameterised actions need a continuous action space

    def _setup(self, loss: LossModule, groups: dict[str, tuple[list, float, float]]) -> None:
        """`groups`: optimiser name -> (parameters, learning rate, weight decay)."""
        self.loss = loss.to(self.device)
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=self.cfg.gamma)
        self.target_updater = ForeachSoftUpdate(self.loss, tau=self.cfg.tau)
        self.params = {name: list(params) for name, (params, _, _) in groups.items()}
        self._optimizers = {name: torch.optim.Adam(self.params[name], lr=lr, weight_decay=wd, fused=True)
                            for name, (_, lr, wd) in groups.items()}
        self.frames_seen = 0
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
        replay_buffer.extend(batch.reshape(-1))
        self.frames_seen += batch.numel()
        if self.frames_seen < cfg.learning_starts:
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


class EpisodicOUNoise(OrnsteinUhlenbeckProcessModule):
    """TorchRL's Ornstein-Uhlenbeck noise, restarted at every episode start.

    The module keeps the process in the tensordict ("_ou_prev_noise", "_ou_steps") and zeroes it
    wherever "is_init" is True. Both need env transforms, which the experiment adds for whatever
    `get_primers_from_module` finds on the policy (unified.experiment.with_policy_transforms, the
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
        """TorchRL's OU step (its formula, its random draw, its clamp to the action spec), written
        out for the common case: one plain action key, the process state present (the primer's),
        and `is_init` shaped like the batch. TorchRL's generic add_sample (nested keys, shape
        checks, clones) and its safe-action hook cost 0.19 ms per call here, 2.3x the actor's MLP,
        on every frame DDPG collects; this costs a third of that. Other cases go to TorchRL's."""
        ou = self.ou
        noise, steps = tensordict.get(ou.noise_key, None), tensordict.get(ou.steps_key, None)
        is_init = tensordict.get(self.is_init_key, None)
        action = tensordict.get(ou.key, None) if isinstance(ou.key, str) else None
        if (noise is None or steps is None or action is None or is_init is None
                or is_init.shape != steps.shape + (1,) or noise.shape != action.shape or action.ndim != steps.ndim + 1):
            tensordict = super().forward(tensordict)
            return tensordict.set(self.ou.key, self._clamp(tensordict.get(self.ou.key)))
        if exploration_type() not in (ExplorationType.RANDOM, None):  # no noise; the clamp still applies
            return tensordict.set(ou.key, self._clamp(action))
        noise = noise.masked_fill(is_init, 0.0)  # a new episode: the process starts again
        steps = steps.masked_fill(is_init.squeeze(-1), 0)
        prev = noise + ou.x0
        noise = (prev + ou.theta * (ou.mu - prev) * ou.dt
                 + ou.current_sigma(steps.unsqueeze(-1).expand_as(prev)) * np.sqrt(ou.dt) * torch.randn_like(prev))
        tensordict.set(ou.noise_key, noise - ou.x0)
        tensordict.set(ou.key, self._clamp(action + self.eps * noise))
        tensordict.set(ou.steps_key, steps + 1)
        return tensordict

    def make_tensordict_primer(self) -> TensorDictPrimer:
        action = self.spec[self.ou.key]
        return TensorDictPrimer(
            {self.ou.noise_key: Unbounded(action.shape, device=action.device),
             self.ou.steps_key: Unbounded((), dtype=torch.int64, device=action.device)},
            expand_specs=True,  # the env's batch dims are added in front
        )


def held_tensors(param_sets) -> tuple:
    """Which tensors these parameter sets hold now (each set's first: its identity and storage); the
    fast losses' bound copies are stale once it changes (`.to(device)`, `load_state_dict(assign=True)`)."""
    return tuple((id(first), first.data_ptr()) for first in (next(iter(params.values(True, True))) for params in param_sets))


def td0_target(nxt: TensorDictBase, gamma: float, next_value: torch.Tensor) -> torch.Tensor:
    """r + gamma * V(s'), cut at terminal states ([B, 1]): TorchRL's TD0Estimator on plain tensors."""
    return nxt["reward"] + gamma * (~nxt["terminated"]).to(next_value.dtype) * next_value


def stacked_q(critics: list, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """[n, B, 1]: each of the twin critics' Q(s, a)."""
    return torch.stack([critic.module(observation, action) for critic in critics])


def twin_critic_loss(loss: LossModule, critics: list, observation, action, target: torch.Tensor) -> torch.Tensor:
    """Each critic's distance to the same target ([B]), summed over the critics, averaged over the batch (as SACLoss and TD3Loss)."""
    predicted = stacked_q(critics, observation, action).squeeze(-1)
    return distance_loss(predicted, target.expand_as(predicted), loss_function=loss.loss_function).sum(0).mean()


class BoundCopies:
    """For the fast losses (FastDDPGLoss, FastTD3Loss, FastSACLoss): plain-module copies of a TorchRL
    loss's networks, each holding the loss's own tensors, so a forward written on plain tensors needs
    no parameter swapping; gradients reach the parameters the optimisers step. Stacked parameters
    (TorchRL's twin critics, batch dim 2) give one copy per slice, bound to views of it: optimiser
    steps and in-place soft updates show in them. The copies live outside the module tree (no new
    checkpoint keys), are rebuilt when the loss's tensors are replaced (`.to(device)`,
    `load_state_dict(assign=True)`), and are left out of deep copies and pickles (deepcopy refuses views)."""

    def _keep_templates(self, **modules) -> None:
        self.__dict__["_templates"] = {name: deepcopy(module) for name, module in modules.items()}
        self.__dict__["_copies"] = self.__dict__["_bound_to"] = None

    def __getstate__(self):
        return {**super().__getstate__(), "_copies": None, "_bound_to": None}

    def _bound_copies(self, watched: list, groups) -> dict:
        """`groups()` -> {name: (template name, parameters)}, called only to (re)bind; `watched`: the
        parameter sets whose tensors, if replaced, make the copies stale."""
        key = held_tensors(watched)
        if self._copies is None or key != self._bound_to:
            def bind(template: str, params: TensorDictBase):
                copy = deepcopy(self._templates[template])
                params.to_module(copy)  # permanent: the copy now holds these very tensors
                return copy

            copies = {name: [bind(template, params[i]) for i in range(params.batch_size[0])] if params.batch_size else bind(template, params)
                      for name, (template, params) in groups().items()}
            self.__dict__["_copies"], self.__dict__["_bound_to"] = copies, key
        return self._copies


class FastDDPGLoss(BoundCopies, DDPGLoss):
    """TorchRL's DDPGLoss (its parameters, targets, TD(0) settings and checkpoint layout), with its
    forward written on plain tensors: the same two losses and the same gradients (tested against
    `DDPGLoss.forward`). Written by hand because TorchRL's forward swaps parameter sets in and out
    of the modules five times per call and copies tensordicts between them: on HalfCheetah with
    [256, 256] and batch 100 (two threads) its forward took 2.2 ms of a 4.4 ms update, this one
    1.5 ms; whole updates: scripts/bench_updates.py. The networks are `BoundCopies`: online and
    target actor and critic, and the critic's parameters detached for the actor's loss."""

    def __init__(self, actor_network, value_network, **kwargs):
        super().__init__(actor_network, value_network, **kwargs)
        self._keep_templates(actor=actor_network, critic=value_network)

    def _bound(self) -> dict:
        actor, target_actor = self.actor_network_params, self.target_actor_network_params
        critic, target_critic = self.value_network_params, self.target_value_network_params
        return self._bound_copies([actor, critic, target_actor, target_critic], lambda: {
            "actor": ("actor", actor), "critic": ("critic", critic), "target_actor": ("actor", target_actor),
            "target_critic": ("critic", target_critic), "frozen_critic": ("critic", critic.detach())})

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        nets = self._bound()
        observation, action = tensordict["observation"].detach(), tensordict["action"].detach()
        nxt = tensordict["next"]
        with torch.no_grad():  # TD(0) target from the target actor and critic, cut at terminal states
            next_observation = nxt["observation"]
            next_q = nets["target_critic"].module(next_observation, deterministic_action(nets["target_actor"], next_observation))
            target = td0_target(nxt, self.value_estimator.gamma, next_q)
        predicted = nets["critic"].module(observation, action)
        loss_value = distance_loss(predicted, target, loss_function=self.loss_function).mean()
        # the actor's loss reaches the critic only through detached parameters: no critic gradient
        q = nets["frozen_critic"].module(observation, deterministic_action(nets["actor"], observation))
        return TensorDict({"loss_actor": -q.mean(), "loss_value": loss_value}, batch_size=[])


@dataclass
class DDPGConfig(ActorCriticConfig):
    name: str = "ddpg"
    critic_weight_decay: float = at_least(0, 1e-2)  # L2 weight decay on the critic (Lillicrap et al.; thesis 2.2)
    ou_theta: float = at_least(0, 0.15)  # OU mean reversion rate: noise -= theta * noise * dt each step
    ou_sigma: float = at_least(0, 0.2)  # OU noise scale (action units): noise += sigma * sqrt(dt) * N(0, 1) each step
    ou_dt: float = positive(1.0)  # OU time step (TorchRL's default 0.01 makes a near random walk, slow to grow)


@ALGORITHMS.register("ddpg", config=DDPGConfig)
class DDPG(OffPolicyActorCritic):
    config_class = DDPGConfig
    LOSS_GROUPS = {"loss_actor": "actor", "loss_value": "critic"}

    def __init__(self, cfg: DDPGConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        self.actor = make_deterministic_actor(network_cfg, observation_shape, action_spec).to(device)
        critic = make_qvalue(network_cfg, observation_shape, action_spec, cfg.critic_action_layer).to(device)
        self.noise = EpisodicOUNoise(action_spec, eps_init=1.0, eps_end=1.0, theta=cfg.ou_theta, sigma=cfg.ou_sigma,
                                     dt=cfg.ou_dt, device=device)  # eps fixed at 1: no annealing
        self.collect_policy = TensorDictSequential(self.actor, self.noise)
        loss = FastDDPGLoss(self.actor, critic, delay_actor=True, delay_value=True, loss_function=cfg.loss_function)
        self._setup(loss, {
            "actor": (loss.actor_network_params.values(True, True), cfg.lr, 0.0),
            "critic": (loss.value_network_params.values(True, True), cfg.critic_lr, cfg.critic_weight_decay),
        })
