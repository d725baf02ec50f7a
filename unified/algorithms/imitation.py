"""What the imitation-learning algorithms (BC, DAgger, GAIL) share: the demonstrations and supervised learning.

- `require_demonstrations`: the dataset of `algo.dataset`, checked against the env's specs;
- `DemonstrationSampler`: uniform minibatches over the dataset and whatever is aggregated later
  (DAgger's tau_E U tau_b);
- `BCLossKind`, `make_bc_loss`: TorchRL's `BCLoss` on a `make_actor` policy (cross-entropy on
  the logits for discrete actions; the TanhNormal's negative log-likelihood or, `loss=mse`, the
  squared error of the deterministic action for continuous ones);
- `bc_steps`, `epoch_steps`: a run of supervised gradient steps, and how many make an epoch.
"""

from __future__ import annotations

import warnings
from typing import Callable, Optional

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import BCLoss

from unified.algorithms.base import Algorithm, clip_and_step
from unified.common.errors import UserError
from unified.common.specs import is_discrete
from unified.config.settings import Choice
from unified.datasets import Demonstrations, load_dataset


class BCLossKind(Choice):
    auto = "auto"  # cross-entropy for discrete actions, nll for continuous ones
    nll = "nll"  # -log pi(a_demo | s) (continuous: TanhNormal likelihood)
    mse = "mse"  # continuous only: (deterministic action - a_demo)^2


class SupervisedImitation(Algorithm):
    """An imitation learner by supervised steps on labelled observations (BC, DAgger): it needs
    demonstrations, and learns from single transitions, without the sequences a recurrent network needs."""

    accepts_recurrent = False
    needs_demonstrations = True


def require_demonstrations(cfg, observation_shape, action_spec, name: str) -> Demonstrations:
    """The dataset of `algo.dataset`, checked against the env's specs (a mismatch is a user mistake)."""
    if not cfg.dataset:
        raise UserError(
            f"algo={name} learns from demonstrations: pass algo.dataset=PATH "
            "(a dataset written by `unified-run mode=record checkpoint.load=RUN_DIR`)"
        )
    demos = load_dataset(cfg.dataset)
    demos.check(observation_shape, action_spec)
    return demos


class DemonstrationSampler:
    """Uniform random minibatches of (observation, action) over the demonstrations plus the
    pairs added later (DAgger's aggregation). Small datasets live on the device; large ones stay
    memory-mapped and are gathered per minibatch."""

    def __init__(self, observations: torch.Tensor, actions: torch.Tensor, action_spec, device: torch.device):
        self.device, self.action_spec = device, action_spec
        self.parts: list[tuple[torch.Tensor, torch.Tensor]] = [(observations, actions)]  # the first: the demonstrations

    def add(self, observations: torch.Tensor, actions: torch.Tensor) -> None:
        if len(observations):
            self.parts.append((observations, actions))

    def __len__(self) -> int:
        return sum(len(o) for o, _ in self.parts)

    def aggregated(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Everything added after the first part (the demonstrations), as two tensors."""
        rest = self.parts[1:]
        if not rest:
            return self.parts[0][0][:0], self.parts[0][1][:0]
        return torch.cat([o for o, _ in rest]), torch.cat([a for _, a in rest])

    def sample(self, batch_size: int, generator: Optional[torch.Generator] = None) -> TensorDict:
        total = len(self)
        if total == 0:
            raise RuntimeError("no demonstrations to sample from")
        idx = torch.randint(total, (batch_size,), generator=generator)
        obs, act, start = [], [], 0
        for o, a in self.parts:
            mine = idx[(idx >= start) & (idx < start + len(o))] - start
            if len(mine):
                obs.append(o[mine.to(o.device)].to(self.device))
                act.append(a[mine.to(a.device)].to(self.device))
            start += len(o)
        return with_observations(
            TensorDict({"action": torch.cat(act)}, batch_size=[batch_size], device=self.device), torch.cat(obs)
        )


def with_observations(td: TensorDictBase, observations) -> TensorDictBase:
    """`td` with `observations` under "observation", or, a TensorDict of dict observations, under each of its keys."""
    if isinstance(observations, TensorDictBase):
        return td.update(observations)
    return td.set("observation", observations)


def _bc_loss(actor, **kwargs) -> BCLoss:
    with warnings.catch_warnings():  # torchrl 0.14's BCLoss warns about its own missing annotation of target params
        warnings.filterwarnings("ignore", message=".*target_actor_network_params.*")
        return BCLoss(actor, **kwargs)


def make_bc_loss(
    actor, action_spec, kind: BCLossKind | str = BCLossKind.auto
) -> Callable[[TensorDictBase], torch.Tensor]:
    """TorchRL's BCLoss on a `make_actor` policy (unified.networks.heads): a function minibatch -> scalar loss.

    Discrete: BCLoss's cross-entropy needs the logits at the action key, so the loss sees the
    actor's logits network followed by a copy of "logits" into "action" (same parameters).
    Continuous: the demonstrator's action, kept strictly inside the bounds (a TanhNormal gives
    the bounds themselves zero density), scored by the policy's log-likelihood (`nll`) or by the
    squared error of its deterministic action (`mse`).
    """
    kind = BCLossKind(kind)
    if is_discrete(action_spec):
        if kind == BCLossKind.mse:
            raise UserError("algo.loss=mse is for continuous actions; this env's are discrete: use algo.loss=auto")
        logits_to_action = TensorDictModule(nn.Identity(), in_keys=["logits"], out_keys=["action"])
        loss = _bc_loss(TensorDictSequential(actor.params_net, logits_to_action), loss_function="cross_entropy")
        return lambda td: loss(td)["loss_bc"]
    low, high = action_spec.space.low, action_spec.space.high
    margin = 1e-4 * (high - low)

    def inside(td: TensorDictBase) -> TensorDictBase:
        return td.set("action", torch.max(torch.min(td["action"].float(), high - margin), low + margin))

    if kind == BCLossKind.mse:
        loss = _bc_loss(actor, loss_function="l2")

        def mse(td):
            with set_exploration_type(ExplorationType.DETERMINISTIC):  # the action the policy takes in evaluation
                return loss(inside(td.clone(False)))["loss_bc"]

        return mse
    loss = _bc_loss(actor)  # float actions + a loc/scale actor: BCLoss's distribution (NLL) path
    return lambda td: loss(inside(td.clone(False)))["loss_bc"]


def bc_steps(
    sampler: DemonstrationSampler, loss_fn, params, optimizer, steps: int, batch_size: int, max_grad_norm: float
) -> float:
    """`steps` gradient steps of supervised learning; returns the mean loss."""
    total = 0.0
    for _ in range(steps):
        loss = loss_fn(sampler.sample(batch_size))
        clip_and_step(loss, params, optimizer, max_grad_norm)
        total += float(loss.detach())
    return total / max(steps, 1)


def epoch_steps(size: int, batch_size: int, epochs: float) -> int:
    """Gradient steps in `epochs` passes over `size` pairs (thesis: an epoch = dataset size / batch size)."""
    return max(1, round(epochs * size / batch_size))
