"""DAgger: dataset aggregation (Ross, Gordon and Bagnell, 2011), in the thesis's form and the standard one.

Thesis Algorithm 6 (section 3.3): simulators give no expert to ask, so an *expert network* is
first trained by supervised learning on the demonstrations (`algo.dataset`), once, and then
consulted; the *learner* starts as a copy of it (pi_0 = pi_E). While collecting, each env acts
with the expert's action with probability beta and with the learner's otherwise. The visited
states go into a buffer tau_b, labelled with the expert's action there (DAgger's
tau_i = {s, pi*(s)}); when tau_b holds `aggregate_every` interactions it is aggregated into the
dataset (tau_E <- tau_E U tau_b), the learner is trained on the aggregate for `epochs` epochs
(an epoch: aggregate size / batch size steps) and beta is updated: 1 before the first update,
then `beta ** n` after the n-th (`beta_schedule=geometric`, Ross et al.'s p^(i-1) with the
thesis's beta 0.5). Algorithm 6 prints the update as "beta = beta^n" applied to the current
beta, which compounds (0.5, 0.25, 0.0156, ...): `beta_schedule=literal` does exactly that, and
`labels=executed` stores the action actually taken, as its "add (s_t, a_t)" reads literally.

Standard DAgger: `algo.expert=PATH` names a trained checkpoint (any algorithm with a
non-recurrent policy, loaded with torch.load(weights_only=True) via unified.loop.checkpoint); it acts
with probability beta and labels every state the learner visits. `algo.dataset` is then optional
(without it the first buffer is the expert's own states, beta being 1).

Evaluation runs the learner alone, greedily. Both policies act greedily while collecting (the
mode of their distributions): the mixture is the only exploration. Supervised learning is
unified.networks.heads's actor with TorchRL's BCLoss (imitation.py), so the learner is a PPO/GAIL-style policy.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Optional

import torch
from omegaconf import OmegaConf
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, exploration_type, set_exploration_type

from unified.algorithms.base import ALGORITHMS, AlgoConfig, make_adam
from unified.algorithms.imitation import (
    BCLossKind,
    DemonstrationSampler,
    SupervisedImitation,
    bc_steps,
    epoch_steps,
    make_bc_loss,
    require_demonstrations,
)
from unified.common.errors import UserError, short
from unified.common.safe_io import read_run_config
from unified.common.specs import action_spec_label
from unified.config.settings import Choice, positive, unit_interval
from unified.loop import checkpoint as ckpt
from unified.networks.base import input_keys, is_dict_shape, shape_label
from unified.networks.heads import make_actor


class BetaSchedule(Choice):
    geometric = "geometric"  # beta ** n after the n-th learner update
    literal = "literal"  # Algorithm 6 as printed: beta <- beta ** n, compounding


class Labels(Choice):
    expert = "expert"  # the expert's action at every visited state (DAgger)
    executed = "executed"  # the action that was taken (Algorithm 6's (s_t, a_t) read literally)


@dataclass
class DAggerConfig(AlgoConfig):
    name: str = "dagger"
    dataset: Optional[str] = None  # demonstrations (thesis variant: what the expert network learns from)
    expert: Optional[str] = (
        None  # standard variant: a trained run folder or checkpoint that labels the learner's states
    )
    lr: float = positive(1e-3)  # thesis (3DBall): 1e-4
    steps_per_batch: int = positive(32)
    batch_size: int = positive(32)  # thesis: 32
    expert_epochs: float = positive(
        20.0
    )  # thesis variant: supervised epochs of the expert network on the dataset, once
    aggregate_every: int = positive(
        10_000
    )  # interactions in the buffer before each aggregation and learner update (thesis: 10000)
    epochs: float = positive(2.0)  # learner epochs on the aggregate at each update (thesis: 100)
    beta: float = unit_interval(0.5)  # the schedule's base (thesis: 0.5)
    beta_schedule: BetaSchedule = BetaSchedule.geometric
    labels: Labels = Labels.expert
    learner_from_expert: bool = True  # thesis variant: the learner starts as a copy of the trained expert network
    loss: BCLossKind = BCLossKind.auto  # supervised loss (imitation.py)


def next_beta(beta: float, updates: int, base: float, schedule: BetaSchedule | str) -> float:
    """beta after the `updates`-th learner update (beta is 1 before the first)."""
    if BetaSchedule(schedule) == BetaSchedule.geometric:
        return base**updates
    if beta == 1.0:  # Algorithm 6: "if beta = 1 then beta = 0.5"; then "beta = beta ^ n_of_updates"
        beta = base
    return beta**updates


class MixturePolicy(TensorDictModuleBase):
    """Acts with the expert's action with probability `beta` (per env and step), the learner's
    otherwise, and writes the expert's action as "expert_action" (the label). Under
    deterministic exploration (evaluation) it is the learner alone."""

    def __init__(self, expert, learner, beta: float = 1.0):
        super().__init__()
        self.expert, self.learner, self.beta = expert, learner, beta
        self.in_keys = list(dict.fromkeys([*learner.in_keys, *expert.in_keys]))
        self.out_keys = ["action", "expert_action"]

    def train(self, mode: bool = True):
        super().train(mode)
        self.expert.eval()  # the expert never explores (no dropout), whatever the loop asks
        return self

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        evaluating = exploration_type() == ExplorationType.DETERMINISTIC
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            learner = self.learner(td.select(*self.learner.in_keys).clone(False)).get("action")
            if evaluating:
                return td.set("action", learner)
            expert = self.expert(td.select(*self.expert.in_keys).clone(False)).get("action").to(learner.dtype)
        use_expert = torch.rand(td.batch_size, device=learner.device) < self.beta
        use_expert = use_expert.reshape(*use_expert.shape, *([1] * (learner.ndim - use_expert.ndim)))
        return td.set("action", torch.where(use_expert, expert, learner)).set("expert_action", expert)


def load_expert(path: str, observation_shape, action_spec, device: torch.device):
    """The policy of a trained checkpoint (run folder or checkpoints/ckpt_*), rebuilt from its
    run's config.yaml (TorchRL's stock modules) and loaded without executing code (unified.loop.checkpoint)."""
    from unified.networks import NETWORKS, is_recurrent

    try:
        found = ckpt.find_checkpoint(path)
        meta, state = ckpt.read_checkpoint(found)
    except UserError as err:
        raise UserError(str(err).replace("checkpoint.load=", "algo.expert=", 1)) from None
    want_spec = action_spec_label(action_spec)
    if meta.get("observation_shape") != shape_label(observation_shape) or meta.get("action_spec") != want_spec:
        raise UserError(
            f"algo.expert={path} acts on observations {short(meta.get('observation_shape'))} "
            f"with actions {meta.get('action_spec')}, "
            f"this env has {short(shape_label(observation_shape))} and {want_spec}; pass an expert trained on this env"
        )
    config = found.parent.parent / "config.yaml"
    run_cfg = read_run_config(
        config, fix="pass as algo.expert a checkpoint inside its run folder, as unified-run wrote it"
    )
    try:
        entry = ALGORITHMS[meta["algo"]]
        algo_cfg = OmegaConf.merge(OmegaConf.structured(entry.config), run_cfg.algo)
        net_cfg = OmegaConf.merge(OmegaConf.structured(NETWORKS[meta["network"]].config), run_cfg.network)
    except UserError:
        raise
    except Exception as err:  # missing or damaged config.yaml
        raise UserError(
            f"algo.expert={path}: cannot rebuild the expert from {config} ({type(err).__name__}); "
            "pass a checkpoint inside its run folder, as unified-run wrote it"
        ) from None
    if is_recurrent(net_cfg):
        raise UserError(
            f"algo.expert={path} is a recurrent ({net_cfg.name}) policy; "
            "DAgger needs a feed-forward expert (mlp or cnn)"
        )
    expert = entry.target(algo_cfg, net_cfg, observation_shape, action_spec, device)
    try:
        expert.load_state_dict(state["algorithm"])
    except (KeyError, RuntimeError, ValueError, TypeError, IndexError, AttributeError) as err:
        raise UserError(
            f"algo.expert={path} does not fit its own config ({type(err).__name__}); pass an intact checkpoint"
        ) from None
    policy = expert.collect_policy
    for p in policy.parameters():
        p.requires_grad_(False)
    return policy.eval()


def _observation_state(observations) -> dict:
    """Observations as a checkpoint keeps them: {"observation": tensor}, or dict observations' {"observations": {key:
    tensor}} (plain tensors: torch.load(weights_only=True) reads them)."""
    if isinstance(observations, TensorDictBase):
        return {"observations": {key: observations.get(key).cpu() for key in observations.keys()}}
    return {"observation": observations.cpu()}


def _observations_of(state: dict, device):
    if "observations" in state:
        items = {key: value.to(device) for key, value in state["observations"].items()}
        return TensorDict(items, batch_size=[len(state["action"])], device=device)
    return state["observation"].to(device)


@ALGORITHMS.register("dagger", config=DAggerConfig)
class DAgger(SupervisedImitation):
    collects_in_workers = (
        False  # beta, the expert's share of the collection policy, is a plain attribute the workers never receive
    )

    def __init__(self, cfg: DAggerConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        self.standard = bool(cfg.expert)
        if cfg.dataset or not self.standard:
            self.demonstrations = require_demonstrations(cfg, observation_shape, action_spec, "dagger")
        self.learner = make_actor(network_cfg, observation_shape, action_spec).to(device)
        if self.standard:
            self.expert = load_expert(cfg.expert, observation_shape, action_spec, device)
            self.expert_net = None
        else:
            self.expert_net = make_actor(network_cfg, observation_shape, action_spec).to(device)
            self.expert = self.expert_net
        self.collect_policy = MixturePolicy(self.expert, self.learner, beta=1.0)
        self.loss = make_bc_loss(self.learner, action_spec, cfg.loss)
        self.params = list(self.learner.parameters())
        self.optimizer = make_adam(self.params, cfg.lr)
        if self.demonstrations is not None:
            obs, act = self.demonstrations.pairs(device, input_keys(observation_shape))
        elif is_dict_shape(observation_shape):  # dict observations: a TensorDict of the keys
            obs = TensorDict({k: torch.zeros((0, *s)) for k, s in observation_shape.items()}, [0], device=device)
            act = torch.zeros((0, *action_spec.shape), dtype=action_spec.dtype, device=device)
        else:
            obs = torch.zeros((0, *observation_shape), device=device)
            act = torch.zeros((0, *action_spec.shape), dtype=action_spec.dtype, device=device)
        self.sampler = DemonstrationSampler(obs, act, action_spec, device)  # tau_E: the dataset, then the aggregates
        self.buffer: list[tuple[torch.Tensor, torch.Tensor]] = []  # tau_b
        self.beta, self.updates, self.started = 1.0, 0, False

    # ------------------------------------------------------------------ schedule state
    @property
    def buffered(self) -> int:
        return sum(len(o) for o, _ in self.buffer)

    def modules(self):
        out = {"actor": self.learner}
        if self.expert_net is not None:
            out["expert"] = self.expert_net
        return out

    def optimizers(self):
        return {"optimizer": self.optimizer}

    def extra_state(self) -> dict:
        agg_obs, agg_act = self.sampler.aggregated()
        buf = self._buffer_tensors()
        return {
            "beta": self.beta,
            "updates": self.updates,
            "started": self.started,
            "aggregated": {**_observation_state(agg_obs), "action": agg_act.cpu()},
            # the sampler gathers a minibatch part by part: the same parts keep its order exactly
            "aggregated_parts": [len(o) for o, _ in self.sampler.parts[1:]],
            "buffer": {**_observation_state(buf[0]), "action": buf[1].cpu()},
        }

    def load_extra_state(self, state: dict) -> None:
        if not state:
            return
        self.beta, self.updates, self.started = float(state["beta"]), int(state["updates"]), bool(state["started"])
        self.collect_policy.beta = self.beta
        self.sampler.parts = self.sampler.parts[:1]
        observations, actions = (
            _observations_of(state["aggregated"], self.device),
            state["aggregated"]["action"].to(self.device),
        )
        sizes = state.get("aggregated_parts", [len(observations)])
        for part in zip(observations.split(sizes), actions.split(sizes)):
            self.sampler.add(*part)
        self.buffer = []
        if len(state["buffer"]["action"]):
            self.buffer.append(
                (_observations_of(state["buffer"], self.device), state["buffer"]["action"].to(self.device))
            )

    def _buffer_tensors(self) -> tuple[torch.Tensor, torch.Tensor]:
        if not self.buffer:
            return self.sampler.parts[0][0][:0], self.sampler.parts[0][1][:0]
        return torch.cat([o for o, _ in self.buffer]), torch.cat([a for _, a in self.buffer])

    # ------------------------------------------------------------------ learning
    def start(self) -> dict:
        """The supervised stage, once, before the first batch is collected (the experiment calls it on
        the training clock; `update` runs it too if nobody did): Algorithm 6 trains the expert
        network before its loop, so the first interactions are the trained expert's (beta = 1)."""
        if self.started:
            return {}
        logs = {}
        cfg = self.cfg
        if self.expert_net is not None:  # thesis variant: the expert network learns the dataset, once
            expert_loss = make_bc_loss(self.expert_net, self.action_spec, cfg.loss)
            params = list(self.expert_net.parameters())
            steps = epoch_steps(len(self.sampler), cfg.batch_size, cfg.expert_epochs)
            logs["loss_expert"] = bc_steps(
                self.sampler, expert_loss, params, make_adam(params, cfg.lr), steps, cfg.batch_size, cfg.max_grad_norm
            )
            self.expert_net.eval()
            if cfg.learner_from_expert:  # pi_0 = pi_E
                self.learner.load_state_dict(copy.deepcopy(self.expert_net.state_dict()))
        if len(self.sampler) and not (self.expert_net is not None and cfg.learner_from_expert):
            steps = epoch_steps(len(self.sampler), cfg.batch_size, cfg.epochs)
            logs["loss_bc"] = bc_steps(
                self.sampler, self.loss, self.params, self.optimizer, steps, cfg.batch_size, cfg.max_grad_norm
            )
        self.started = True
        return logs

    def update(self, batch: TensorDictBase, replay_buffer=None) -> dict[str, float]:
        cfg = self.cfg
        logs = self.start()
        label_key = "expert_action" if Labels(cfg.labels) == Labels.expert else "action"
        if is_dict_shape(self.observation_shape):  # dict observations: a TensorDict of the policy's keys
            obs = batch.select(*self.observation_shape).reshape(-1)
        else:
            obs = batch["observation"].reshape(-1, *self.observation_shape)
        labels = batch[label_key].reshape(-1, *self.action_spec.shape).to(self.action_spec.dtype)
        self.buffer.append((obs.detach().clone(), labels.detach().clone()))  # tau_b <- tau_b + (s_t, label)
        if self.buffered >= cfg.aggregate_every:
            self.sampler.add(*self._buffer_tensors())  # tau_E <- tau_E U tau_b
            self.buffer = []
            steps = epoch_steps(len(self.sampler), cfg.batch_size, cfg.epochs)
            logs["loss_bc"] = bc_steps(
                self.sampler, self.loss, self.params, self.optimizer, steps, cfg.batch_size, cfg.max_grad_norm
            )
            self.updates += 1
            self.beta = next_beta(self.beta, self.updates, cfg.beta, cfg.beta_schedule)
            self.collect_policy.beta = self.beta
        return {**logs, "beta": self.beta, "aggregate_size": float(len(self.sampler))}
