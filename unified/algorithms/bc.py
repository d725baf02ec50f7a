"""Behaviour cloning: supervised learning of the demonstrator's actions from a dataset.

Pomerleau, "ALVINN", 1989; thesis section 2.3 (the supervised stage of DAgger and GAIL's warm
start). TorchRL pieces: `BCLoss` (cross-entropy on the policy's logits for discrete actions;
for continuous ones the negative log-likelihood of the demonstrator's action under the policy's
TanhNormal, or `loss=mse`: the squared error of the policy's deterministic action),
`ProbabilisticActor` via unified.networks.heads's `make_actor`, so a BC policy is the same kind of
module as a PPO/GAIL actor.

How it plugs into the experiment's loop: the dataset (`algo.dataset=PATH`, written by
`mode=record`) is loaded when the algorithm is built; the loop still collects env interactions
with the current policy, so the thesis's metrics (reward per window against training time)
compare it with RL; `update` ignores the collected batch and takes `updates_per_batch`
gradient steps on dataset minibatches. The loop logs each batch's training return as a share of
the dataset's mean episode return (`return_vs_demonstrations` in updates.csv).
The supervised pieces (the dataset's sampler, the loss) are imitation.py's, shared with DAgger and GAIL.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from tensordict import TensorDictBase

from unified.algorithms.base import ALGORITHMS, AlgoConfig, make_adam
from unified.algorithms.imitation import (
    BCLossKind,
    DemonstrationSampler,
    SupervisedImitation,
    bc_steps,
    make_bc_loss,
    require_demonstrations,
)
from unified.config.settings import positive
from unified.networks.base import input_keys
from unified.networks.heads import make_actor


@dataclass
class BCConfig(AlgoConfig):
    name: str = "bc"
    dataset: Optional[str] = None  # the demonstrations: a dataset folder written by mode=record, or its run folder
    lr: float = positive(1e-3)
    steps_per_batch: int = positive(32)  # env steps per env between updates (the loop's collection, for the metrics)
    batch_size: int = positive(256)  # dataset transitions per gradient step
    updates_per_batch: int = positive(16)  # gradient steps per collected batch
    loss: BCLossKind = BCLossKind.auto


@ALGORITHMS.register("bc", config=BCConfig)
class BC(SupervisedImitation):
    def __init__(self, cfg: BCConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        self.demonstrations = require_demonstrations(cfg, observation_shape, action_spec, "bc")
        self.actor = make_actor(network_cfg, observation_shape, action_spec).to(device)
        self.collect_policy = self.actor
        self.loss = make_bc_loss(self.actor, action_spec, cfg.loss)
        self.params = list(self.actor.parameters())
        self.optimizer = make_adam(self.params, cfg.lr)
        pairs = self.demonstrations.pairs(device, input_keys(observation_shape))  # dict observations: each key
        self.sampler = DemonstrationSampler(*pairs, action_spec, device)

    def modules(self):
        return {"actor": self.actor}

    def optimizers(self):
        return {"optimizer": self.optimizer}

    def update(self, batch: TensorDictBase, replay_buffer=None) -> dict[str, float]:
        loss = bc_steps(
            self.sampler,
            self.loss,
            self.params,
            self.optimizer,
            self.cfg.updates_per_batch,
            self.cfg.batch_size,
            self.cfg.max_grad_norm,
        )
        return {"loss_bc": loss}
