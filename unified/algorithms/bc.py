"""Behaviour cloning: supervised learning of the demonstrator's actions from a dataset.

Pomerleau, "ALVINN", 1989; thesis section 2.3 (the supervised stage of DAgger and GAIL's warm
start). TorchRL pieces: `BCLoss` (cross-entropy on the policy's logits for discrete actions;
for continuous ones the negative log-likelihood of the demonstrator's action under the policy's
TanhNormal, or `loss=mse`: the squared error of the policy's deterministic action),
`ProbabilisticActor` via ppo.py's `make_actor`, so a BC policy is the same kind of module as a
PPO/GAIL actor.

How it plugs into the experiment's loop: the dataset (`algo.dataset=PATH`, written by
`mode=record`) is loaded when the algorithm is built; the loop still collects env interactions
with the current policy, so the thesis's metrics (reward per window against training time)
compare it with RL; `update` ignores the collected batch and takes `updates_per_batch`
gradient steps on dataset minibatches. The loop logs each batch's training return as a share of
the dataset's mean episode return (`return_vs_demonstrations` in updates.csv).

The pieces DAgger and GAIL share live here too: `DemonstrationSampler` (minibatches over the
dataset and whatever is aggregated later) and `make_bc_loss`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from enum import Enum
from typing import Callable, Optional

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import BCLoss

from unified.algorithms.base import ALGORITHMS, AlgoConfig, Algorithm, clip_and_step, is_discrete, make_adam
from unified.algorithms.ppo import make_actor
from unified.config import positive
from unified.datasets import Demonstrations, load_dataset
from unified.errors import UserError


class BCLossKind(str, Enum):
    auto = "auto"  # cross-entropy for discrete actions, nll for continuous ones
    nll = "nll"  # -log pi(a_demo | s) (continuous: TanhNormal likelihood)
    mse = "mse"  # continuous only: (deterministic action - a_demo)^2


@dataclass
class BCConfig(AlgoConfig):
    name: str = "bc"
    dataset: Optional[str] = None  # the demonstrations: a dataset folder written by mode=record, or its run folder
    lr: float = positive(1e-3)
    steps_per_batch: int = positive(32)  # env steps per env between updates (the loop's collection, for the metrics)
    batch_size: int = positive(256)  # dataset transitions per gradient step
    updates_per_batch: int = positive(16)  # gradient steps per collected batch
    loss: BCLossKind = BCLossKind.auto


def require_demonstrations(cfg, observation_shape, action_spec, name: str) -> Demonstrations:
    """The dataset of `algo.dataset`, checked against the env's specs (a mismatch is a user mistake)."""
    if not cfg.dataset:
        raise UserError(f"algo={name} learns from demonstrations: pass algo.dataset=PATH "
                        "(a dataset written by `unified-run mode=record checkpoint.load=RUN_DIR`)")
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
        return TensorDict({"observation": torch.cat(obs), "action": torch.cat(act)}, batch_size=[batch_size], device=self.device)


def _bc_loss(actor, **kwargs) -> BCLoss:
    with warnings.catch_warnings():  # torchrl 0.14's BCLoss warns about its own missing annotation of target params
        warnings.filterwarnings("ignore", message=".*target_actor_network_params.*")
        return BCLoss(actor, **kwargs)


def make_bc_loss(actor, action_spec, kind: BCLossKind | str = BCLossKind.auto) -> Callable[[TensorDictBase], torch.Tensor]:
    """TorchRL's BCLoss on a ppo.py `make_actor` policy: a function minibatch -> scalar loss.

    Discrete: BCLoss's cross-entropy needs the logits at the action key, so the loss sees the
    actor's logits network followed by a copy of "logits" into "action" (same parameters).
    Continuous: the demonstrator's action, kept strictly inside the bounds (a TanhNormal gives
    the bounds themselves zero density), scored by the policy's log-likelihood (`nll`) or by the
    squared error of its deterministic action (`mse`).
    """
    kind = BCLossKind(getattr(kind, "value", kind))
    if is_discrete(action_spec):
        if kind == BCLossKind.mse:
            raise UserError("algo.loss=mse is for continuous actions; this env's are discrete: use algo.loss=auto")
        logits_to_action = TensorDictModule(nn.Identity(), in_keys=["logits"], out_keys=["action"])
        loss = _bc_loss(TensorDictSequential(actor.module[0], logits_to_action), loss_function="cross_entropy")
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


def bc_steps(sampler: DemonstrationSampler, loss_fn, params, optimizer, steps: int, batch_size: int, max_grad_norm: float) -> float:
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


@ALGORITHMS.register("bc", config=BCConfig)
class BC(Algorithm):
    config_class = BCConfig
    networks = ("mlp", "cnn")  # minibatches of single transitions: no sequences for an LSTM
    needs_demonstrations = True

    @staticmethod
    def on_policy() -> bool:
        return True  # no replay buffer: it learns from the dataset, not from the collected batches

    def __init__(self, cfg: BCConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        self.demonstrations = require_demonstrations(cfg, observation_shape, action_spec, "bc")
        self.actor = make_actor(network_cfg, observation_shape, action_spec).to(device)
        self.collect_policy = self.actor
        self.loss = make_bc_loss(self.actor, action_spec, cfg.loss)
        self.params = list(self.actor.parameters())
        self.optimizer = make_adam(self.params, cfg.lr)
        self.sampler = DemonstrationSampler(*self.demonstrations.pairs(device), action_spec, device)

    def modules(self):
        return {"actor": self.actor}

    def optimizers(self):
        return {"optimizer": self.optimizer}

    def update(self, batch: TensorDictBase, replay_buffer=None) -> dict[str, float]:
        loss = bc_steps(self.sampler, self.loss, self.params, self.optimizer, self.cfg.updates_per_batch, self.cfg.batch_size,
                        self.cfg.max_grad_norm)
        return {"loss_bc": loss}
