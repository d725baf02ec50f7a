"""Hand-written stand-ins for TorchRL's off-policy losses and soft target update, swapped in by
unified.fast.accelerate onto the stock objects an algorithm built (`adopt`: the object's class becomes the
subclass, nothing else changes).

Each is the TorchRL class itself (its parameters, targets, TD(0) settings and checkpoint layout)
with its hot method written on plain tensors: the same losses, the same random draws in the same
order and the same gradients (tests/fast/ compares each with the stock class, scripts/bench_updates.py
times them):
  - `FastDQNLoss`, `FastDDPGLoss`, `FastTD3Loss`, `FastSACLoss`: forward (TD3: `actor_loss`,
    `value_loss`) on `BoundCopies` of the loss's networks, with the TD helpers below;
  - `ForeachSoftUpdate`: SoftUpdate's step as one fused lerp over all parameter pairs.
"""

from __future__ import annotations

from copy import deepcopy
from typing import ClassVar

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import DDPGLoss, DQNLoss, LossModule, SACLoss, SoftUpdate, TD3Loss
from torchrl.objectives.sac import compute_rsample_log_prob
from torchrl.objectives.utils import distance_loss

from unified.networks.critics import deterministic_action


# ---------------------------------------------------------------------------- TD helpers on plain tensors
def held_tensors(param_sets) -> tuple:
    """Which tensors these parameter sets hold now (each set's first: its identity and storage); the
    bound copies are stale once it changes (`.to(device)`, `load_state_dict(assign=True)`)."""
    return tuple(
        (id(first), first.data_ptr()) for first in (next(iter(params.values(True, True))) for params in param_sets)
    )


def td0_target(nxt: TensorDictBase, gamma: float, next_value: torch.Tensor) -> torch.Tensor:
    """r + gamma * V(s'), cut at terminal states ([B, 1]): TorchRL's TD0Estimator on plain tensors."""
    return nxt["reward"] + gamma * (~nxt["terminated"]).to(next_value.dtype) * next_value


def stacked_q(critics: list, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """[n, B, 1]: each of the twin critics' Q(s, a)."""
    return torch.stack([critic.module(observation, action) for critic in critics])


def twin_critic_loss(loss: LossModule, critics: list, observation, action, target: torch.Tensor) -> torch.Tensor:
    """Each critic's distance to the same target ([B]), summed over the critics, averaged over the batch
    (as SACLoss and TD3Loss)."""
    predicted = stacked_q(critics, observation, action).squeeze(-1)
    return distance_loss(predicted, target.expand_as(predicted), loss_function=loss.loss_function).sum(0).mean()


# ---------------------------------------------------------------------------- the losses
class BoundCopies:
    """Plain-module copies of a loss's networks holding its tensors (relies on tensordict's `to_module` and
    TorchRL's `*_network_params`): no parameter swapping per call."""

    # Stacked parameters (TorchRL's twin critics, batch dim 2) give one copy per slice, bound to views
    # of it, so optimiser steps and in-place soft updates show in them and gradients reach the
    # parameters the optimisers step. The copies live outside the module tree (no new checkpoint
    # keys), are rebuilt when the loss's tensors are replaced, and are left out of deep copies and
    # pickles (deepcopy refuses views).

    # {copy: (template, the loss's parameter attribute it holds, detached)}: each loss declares its own
    BINDINGS: ClassVar[dict[str, tuple[str, str, bool]]]
    # {template: the loss's attribute holding that network as it was given (TorchRL keeps it in __dict__)}
    TEMPLATES: ClassVar[dict[str, str]]

    @staticmethod
    def takes(loss: LossModule) -> bool:
        """Whether the plain-tensor forward computes what this loss's configuration does."""
        return True

    @classmethod
    def adopt(cls, loss: LossModule) -> None:
        """Makes a stock loss this class, in place: its parameters, buffers and state_dict stay as they are."""
        loss.__class__ = cls
        loss.__dict__["_templates"] = None

    def _keep_templates(self) -> None:
        self.__dict__["_templates"] = {name: deepcopy(self.__dict__[attr]) for name, attr in self.TEMPLATES.items()}
        self.__dict__["_copies"] = self.__dict__["_bound_to"] = None

    def __getstate__(self):
        return {**super().__getstate__(), "_copies": None, "_bound_to": None}

    def _bound(self) -> dict:
        """The copies of BINDINGS, (re)bound when the loss's parameter tensors were replaced."""
        if self.__dict__.get("_templates") is None:
            self._keep_templates()
        sources = {attr: getattr(self, attr) for _, attr, _ in self.BINDINGS.values()}
        key = held_tensors(list(sources.values()))
        if self._copies is None or key != self._bound_to:

            def bind(template: str, params: TensorDictBase):
                copy = deepcopy(self._templates[template])
                params.to_module(copy)  # permanent: the copy now holds these very tensors
                return copy

            copies = {}
            for name, (template, attr, detached) in self.BINDINGS.items():
                params = sources[attr].detach() if detached else sources[attr]
                copies[name] = (
                    [bind(template, params[i]) for i in range(params.batch_size[0])]
                    if params.batch_size
                    else bind(template, params)
                )
            self.__dict__["_copies"], self.__dict__["_bound_to"] = copies, key
        return self._copies


class FastDQNLoss(BoundCopies, DQNLoss):
    """DQNLoss with forward on plain tensors, for a categorical action (relies on its `*_network_params`,
    `double_dqn`, `value_estimator.gamma`, `loss_function`): TorchRL's swaps parameter sets and copies tensordicts
    per call.

    It writes no "td_error" priorities into the sample (unified's replay buffers sample uniformly)."""

    BINDINGS = {"q": ("q", "value_network_params", False), "target_q": ("q", "target_value_network_params", False)}
    TEMPLATES = {"q": "value_network"}

    @staticmethod
    def takes(loss: DQNLoss) -> bool:
        return loss.action_space == "categorical"  # an index action (unified's Categorical specs), not one-hot

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        nets = {name: actor.module[0].module for name, actor in self._bound().items()}  # QValueActor -> its Q-network
        q = nets["q"](tensordict["observation"])
        action = tensordict["action"]
        predicted = q.gather(-1, action if action.ndim == q.ndim else action.unsqueeze(-1)).squeeze(-1)
        nxt = tensordict["next"]
        with torch.no_grad():  # TD(0) target, in DQNLoss's order of network calls (dropout draws alike)
            next_observation = nxt["observation"]
            if self.double_dqn:
                next_action = nets["q"](next_observation).argmax(-1, keepdim=True)
                next_value = nets["target_q"](next_observation).gather(-1, next_action)
            else:
                next_value = nets["target_q"](next_observation).max(-1, keepdim=True).values
            target = td0_target(nxt, self.value_estimator.gamma, next_value).squeeze(-1)
        return TensorDict({"loss": distance_loss(predicted, target, self.loss_function).mean()}, batch_size=[])


class FastDDPGLoss(BoundCopies, DDPGLoss):
    """DDPGLoss with forward on plain tensors (relies on its `*_network_params`, `value_estimator.gamma`,
    `loss_function`): TorchRL's swaps parameter sets and copies tensordicts per call."""

    # online and target actor and critic, and the critic's parameters detached for the actor's loss
    BINDINGS = {
        "actor": ("actor", "actor_network_params", False),
        "critic": ("critic", "value_network_params", False),
        "target_actor": ("actor", "target_actor_network_params", False),
        "target_critic": ("critic", "target_value_network_params", False),
        "frozen_critic": ("critic", "value_network_params", True),
    }
    TEMPLATES = {"actor": "actor_network", "critic": "value_network"}

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        nets = self._bound()
        observation, action = tensordict["observation"].detach(), tensordict["action"].detach()
        nxt = tensordict["next"]
        with torch.no_grad():  # TD(0) target from the target actor and critic, cut at terminal states
            next_observation = nxt["observation"]
            next_q = nets["target_critic"].module(
                next_observation, deterministic_action(nets["target_actor"], next_observation)
            )
            target = td0_target(nxt, self.value_estimator.gamma, next_q)
        predicted = nets["critic"].module(observation, action)
        loss_value = distance_loss(predicted, target, loss_function=self.loss_function).mean()
        # the actor's loss reaches the critic only through detached parameters: no critic gradient
        q = nets["frozen_critic"].module(observation, deterministic_action(nets["actor"], observation))
        return TensorDict({"loss_actor": -q.mean(), "loss_value": loss_value}, batch_size=[])


class FastTD3Loss(BoundCopies, TD3Loss):
    """TD3Loss with actor_loss / value_loss on plain tensors (relies on its `*_network_params`, `policy_noise`,
    `noise_clip`, `min_action`, `max_action`): TorchRL's vmaps the twin critics over tensordicts."""

    # online and target actor, each critic's slice of the stacked online parameters, of the target
    # buffers, and of the online parameters detached for the actor's loss
    BINDINGS = {
        "actor": ("actor", "actor_network_params", False),
        "target_actor": ("actor", "target_actor_network_params", False),
        "critic": ("qvalue", "qvalue_network_params", False),
        "target_critic": ("qvalue", "target_qvalue_network_params", False),
        "frozen_critic": ("qvalue", "qvalue_network_params", True),
    }
    TEMPLATES = {"actor": "actor_network", "qvalue": "qvalue_network"}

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
        noise = (torch.randn_like(action) * self.policy_noise).clamp(
            -self.noise_clip, self.noise_clip
        )  # drawn first, as TD3Loss
        with torch.no_grad():
            next_observation = nxt["observation"]
            next_action = (deterministic_action(nets["target_actor"], next_observation) + noise).clamp(
                self.min_action, self.max_action
            )
            next_q = stacked_q(nets["target_critic"], next_observation, next_action).min(0)[0]
            target = td0_target(nxt, self.value_estimator.gamma, next_q).squeeze(-1)
        return twin_critic_loss(self, nets["critic"], observation, action, target), {}

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        loss_actor, _ = self.actor_loss(tensordict)
        loss_qvalue, _ = self.value_loss(tensordict)
        return TensorDict({"loss_actor": loss_actor, "loss_qvalue": loss_qvalue}, batch_size=[])


class FastSACLoss(BoundCopies, SACLoss):
    """SACLoss (version 2) with forward on plain tensors (relies on its `_alpha`, `_alpha_loss`, `_version`,
    `*_network_params`): TorchRL's vmaps the twin critics and swaps parameters per call."""

    # the actor (unified.networks.heads.Actor), each critic's slice of the stacked online parameters,
    # of the target buffers, and of the online parameters detached for the actor's loss
    BINDINGS = {
        "actor": ("actor", "actor_network_params", False),
        "critic": ("qvalue", "qvalue_network_params", False),
        "target_critic": ("qvalue", "target_qvalue_network_params", False),
        "frozen_critic": ("qvalue", "qvalue_network_params", True),
    }
    TEMPLATES = {"actor": "actor_network", "qvalue": "qvalue_network"}

    @staticmethod
    def takes(loss: SACLoss) -> bool:
        return loss._version == 2 and not loss.skip_done_states  # version 2: no value network

    def _sample(self, actor, observation: torch.Tensor):
        """A reparameterised action and its log-prob, as the actor's get_dist and compute_rsample_log_prob."""
        loc, scale = actor.param_split.module(actor.network.module(observation))
        dist = actor.dist_module
        return compute_rsample_log_prob(dist.distribution_class(loc=loc, scale=scale, **dist.distribution_kwargs))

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
        return TensorDict(
            {
                "loss_actor": loss_actor,
                "loss_qvalue": loss_qvalue,
                "loss_alpha": loss_alpha,
                "alpha": alpha,
                "entropy": -log_prob.detach().mean(),
            },
            batch_size=[],
        )


# ---------------------------------------------------------------------------- target networks
class ForeachSoftUpdate(SoftUpdate):
    """SoftUpdate's step as one fused `torch._foreach_lerp_` (relies on its `_sources`, `_targets`, `eps`): TorchRL's
    walks the pairs one by one through TensorDict lookups."""

    @staticmethod
    def takes(updater: SoftUpdate) -> bool:
        return True

    @classmethod
    def adopt(cls, updater: SoftUpdate) -> None:
        updater.__class__ = cls
        updater._pair_tensors()

    def _pair_tensors(self) -> None:
        keys = list(self._sources.keys(True, True))  # the distinct pairs init_ kept
        self._source_data = [self._sources.get(key).data for key in keys]
        self._target_data = [
            self._targets.get(("target_" + key[0], *key[1:]) if isinstance(key, tuple) else "target_" + key).data
            for key in keys
        ]

    @torch.no_grad()
    def step(self) -> None:
        torch._foreach_lerp_(
            self._target_data, self._source_data, 1 - self.eps
        )  # target <- (1 - tau) target + tau online
