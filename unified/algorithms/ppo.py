"""PPO with the clipped surrogate objective and GAE.

Schulman et al., "Proximal Policy Optimization Algorithms", 2017; GAE: Schulman et al., 2015.
TorchRL pieces: `ClipPPOLoss`, `GAE`, `ProbabilisticActor` (Categorical for discrete actions,
TanhNormal bounded by the action spec for continuous ones), `ValueOperator`.
Thesis Algorithm 5 (section 3.3) is this with one env; here several envs feed each batch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.modules import NormalParamExtractor, ProbabilisticActor, TanhNormal, set_recurrent_mode
from torch.distributions import Categorical as CategoricalDist
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE
from torchrl.envs.utils import ExplorationType, exploration_type

from unified.algorithms.base import ALGORITHMS, AlgoConfig, Algorithm, clip_and_step, make_adam, is_discrete, num_actions
from unified.config import at_least, positive, unit_interval
from unified.networks import build_network, build_trunk, is_recurrent


@dataclass
class PPOConfig(AlgoConfig):
    name: str = "ppo"
    lr: float = positive(2.5e-3)
    steps_per_batch: int = positive(32)
    epochs: int = positive(4)  # passes over each batch
    minibatches: int = positive(4)  # minibatches per pass
    lmbda: float = unit_interval(0.95)  # GAE lambda
    clip_epsilon: float = positive(0.2)  # ratio clip
    entropy_coeff: float = at_least(0, 0.0)  # entropy bonus weight
    critic_coeff: float = at_least(0, 0.5)  # value loss weight
    normalize_advantage: bool = True  # per minibatch
    max_grad_norm: float = at_least(0, 0.5)
    # actor and critic share the network up to its last hidden layer (or an LSTM's output), each with its own
    # linear output layer (Mnih et al. 2016, Schulman et al. 2017 on Atari): the loss runs the
    # trunk once per minibatch, not twice
    shared_network: bool = False


def trunk_and_head(trunk: TensorDictModule, out_features: int, out_key: str) -> TensorDictSequential:
    """A `build_trunk` trunk and a linear output layer of its own (module[1], reading "trunk")."""
    head = TensorDictModule(nn.Linear(trunk.out_features, out_features), in_keys=["trunk"], out_keys=[out_key])
    return TensorDictSequential(trunk, head)


def _plain_module(module: TensorDictModule) -> nn.Module:
    """The nn.Module of a chain of one-input, one-output TensorDict modules."""
    if isinstance(module, TensorDictSequential):
        return nn.Sequential(*(_plain_module(m) for m in module.module))
    return module.module


def make_actor(network_cfg, observation_shape, action_spec, trunk: Optional[TensorDictModule] = None) -> ProbabilisticActor:
    """Categorical policy over logits (discrete) or TanhNormal within the action bounds; on a
    `build_trunk` trunk plus its own linear layer if one is given."""
    n = num_actions(action_spec)

    def network(out_features: int, out_key: str):
        if trunk is None:
            return build_network(network_cfg, observation_shape, out_features, out_key)
        return trunk_and_head(trunk, out_features, out_key)

    if is_discrete(action_spec):
        net = network(n, "logits")
        return ProbabilisticActor(net, in_keys=["logits"], spec=action_spec, distribution_class=CategoricalDist, return_log_prob=True)
    net = network(2 * n, "actor_params")
    split = TensorDictModule(NormalParamExtractor(), in_keys=["actor_params"], out_keys=["loc", "scale"])
    return ProbabilisticActor(
        TensorDictSequential(net, split),
        in_keys=["loc", "scale"],
        spec=action_spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=True,
    )


class CategoricalSampler(nn.Module):
    """Acting with a Categorical policy in one module: logits, the sampled action, its log-prob.

    Hand-written for speed, not function: ProbabilisticActor's distribution plumbing is about half
    of each acting call at the N envs we train with (measured 0.36 vs 0.18 ms per call at N=16,
    scripts/bench_cartpole.py shows the effect). Same logits network, same distribution and the same
    draw as torch's Categorical.sample (multinomial over the softmax, with replacement), so a seed
    gives the same actions; the greedy action under ExplorationType.DETERMINISTIC or MODE (eval).
    """

    def __init__(self, logits_net: nn.Module):
        super().__init__()
        self.logits_net = logits_net

    def forward(self, observation: torch.Tensor):
        logits = self.logits_net(observation)
        log_probs = torch.log_softmax(logits, -1)
        flat = log_probs.reshape(-1, log_probs.shape[-1])
        if exploration_type() in (ExplorationType.DETERMINISTIC, ExplorationType.MODE):
            action = flat.argmax(-1, keepdim=True)
        else:
            action = torch.multinomial(torch.softmax(logits.reshape(flat.shape), -1), 1, True)
        log_prob = flat.gather(-1, action).reshape(log_probs.shape[:-1])
        return logits, action.reshape(log_probs.shape[:-1]), log_prob


def make_shared_actor_critic(network_cfg, observation_shape, action_spec, device):
    """`algo.shared_network`: an actor and a V(s) critic on one `build_trunk` trunk, each with its own
    linear layer; returns them and the critic's head alone, the critic to give a loss. ClipPPOLoss and
    ReinforceLoss run the actor before the critic on the same tensordict (torchrl 0.14), so that head
    reads the "trunk" the actor's pass wrote, gradient and all: the trunk runs once per loss call
    (tests/test_algos_onpolicy.py checks losses and gradients against a critic re-running the trunk)."""
    trunk = build_trunk(network_cfg, observation_shape)
    actor = make_actor(network_cfg, observation_shape, action_spec, trunk).to(device)
    critic = trunk_and_head(trunk, 1, "state_value").to(device)  # V(s) from an observation (GAE, baselines)
    return actor, critic, critic.module[1]


def make_collect_policy(actor: ProbabilisticActor, network_cfg, action_spec) -> TensorDictModuleBase:
    """The module that acts: `actor` itself, or for a discrete, non-recurrent one the faster
    CategoricalSampler over the same logits network (shared parameters: training it trains both)."""
    if not is_discrete(action_spec) or is_recurrent(network_cfg):
        return actor
    net = actor.module[0]  # the module writing "logits" (make_actor): one, or a trunk and a head
    logits_net = _plain_module(net)
    return TensorDictModule(CategoricalSampler(logits_net), in_keys=list(net.in_keys), out_keys=["logits", "action", "action_log_prob"])


@ALGORITHMS.register("ppo", config=PPOConfig)
class PPO(Algorithm):
    config_class = PPOConfig

    @staticmethod
    def on_policy() -> bool:
        return True

    def __init__(self, cfg: PPOConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        self.recurrent = is_recurrent(network_cfg)
        if cfg.shared_network:
            self.actor, self.critic, loss_critic = make_shared_actor_critic(network_cfg, observation_shape, action_spec, device)
        else:
            self.actor = make_actor(network_cfg, observation_shape, action_spec).to(device)
            self.critic = loss_critic = build_network(network_cfg, observation_shape, 1, "state_value").to(device)  # V(s)
        self.collect_policy = make_collect_policy(self.actor, network_cfg, action_spec)
        # A recurrent critic's values are computed on whole sequences first (GAE's vmap over
        # (state, next state) cannot run an LSTM); GAE without a value network then reads them.
        self.advantage = GAE(gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=None if self.recurrent else self.critic,
                             average_gae=False)
        self.loss = ClipPPOLoss(
            self.actor,
            loss_critic,
            clip_epsilon=cfg.clip_epsilon,
            entropy_bonus=cfg.entropy_coeff > 0,
            entropy_coeff=cfg.entropy_coeff,
            critic_coeff=cfg.critic_coeff,
            normalize_advantage=cfg.normalize_advantage,
            loss_critic_type="l2",
            # no target networks here, so the modules are called directly: skipping the functional
            # parameter swap (and the unlogged explained variance) measured ~16% off each gradient step
            functional=False,
            log_explained_variance=False,
        )
        self.optimizer = make_adam(self.loss.parameters(), cfg.lr)

    def modules(self):
        return {"actor": self.actor, "critic": self.critic}

    def optimizers(self):
        return {"optimizer": self.optimizer}

    def update(self, batch: TensorDictBase, replay_buffer=None) -> dict[str, float]:
        cfg = self.cfg
        # batch is [num_envs, T]: GAE runs along the time dim; a recurrent net sees whole sequences.
        with torch.no_grad():
            if self.recurrent:
                self._sequence_values(batch)
            self.advantage(batch)
        logs = {"loss_objective": 0.0, "loss_critic": 0.0, "loss_entropy": 0.0}
        n_updates = 0
        params = list(self.loss.parameters())
        for _ in range(cfg.epochs):
            for minibatch in self._minibatches(batch):
                with set_recurrent_mode(self.recurrent):
                    out = self.loss(minibatch)
                loss = out["loss_objective"] + out["loss_critic"] + out.get("loss_entropy", torch.zeros((), device=self.device))
                clip_and_step(loss, params, self.optimizer, cfg.max_grad_norm)
                for k in logs:
                    if k in out.keys():
                        logs[k] += float(out[k].detach())
                n_updates += 1
        return {k: v / n_updates for k, v in logs.items()}

    def _sequence_values(self, batch: TensorDictBase) -> None:
        """V(s_t) and V(s_t+1) from the recurrent critic, run over each env's sequence."""
        keys = [*self.critic.in_keys, "is_init"]
        root = batch.select(*keys, strict=False)
        nxt = batch.get("next").select(*keys, strict=False)
        # a sequence restarts where the env was reset, in the "next" view too
        nxt.set("is_init", nxt.get("is_init") | root.get("is_init"))
        with set_recurrent_mode(True):
            batch.set("state_value", self.critic(root).get("state_value"))
            batch.set(("next", "state_value"), self.critic(nxt).get("state_value"))

    def _minibatches(self, batch: TensorDictBase):
        """Random minibatches; sequences (the env dim) are kept whole for a recurrent net."""
        if self.recurrent:
            order = torch.randperm(batch.shape[0], device=batch.device)
            for idx in order.chunk(min(self.cfg.minibatches, batch.shape[0])):
                yield batch[idx]
        else:
            flat = batch.reshape(-1)
            order = torch.randperm(flat.shape[0], device=flat.device)
            for idx in order.chunk(self.cfg.minibatches):
                yield flat[idx]
