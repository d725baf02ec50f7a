"""Advantage Actor-Critic: the policy gradient with a learned critic's advantage.

Mnih et al., "Asynchronous Methods for Deep Reinforcement Learning", 2016 (its synchronous form);
thesis section 2.2 and Algorithm 3 (section 3.3). TorchRL pieces: `A2CLoss` (-log pi(a|s) * A,
the critic's value loss, an entropy bonus), `GAE` / `TD0Estimator` for the advantage,
unified.networks.heads's `make_actor`, and for the thesis's variant the experiment's replay
buffer (a `TensorDictReplayBuffer`, asked for by `replay_buffer_size()`).

- `replay=false` (default), the standard on-policy form: each batch [num_envs, T] gives the
  advantages by GAE along time (lmbda=1: n-step returns bootstrapped from V at the batch end),
  then one gradient step on the whole batch. Works with mlp, cnn and lstm networks.
- `replay=true`, the thesis's Algorithm 3: every transition goes into a replay buffer, and each
  gradient step learns from a random minibatch of it with the TD(0) advantage
  A = r + gamma V(s') - V(s) (no importance correction for the older policies, as in the
  thesis). Single sampled transitions carry no sequence for an LSTM, so it needs mlp or cnn.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.modules import set_recurrent_mode
from torchrl.objectives import A2CLoss
from torchrl.objectives.value import GAE, TD0Estimator

from unified.algorithms.base import (
    ALGORITHMS,
    AlgoConfig,
    Algorithm,
    clip_and_step,
    make_adam,
    mean_logs,
    sequence_values,
)
from unified.common.errors import UserError
from unified.config.settings import at_least, positive, unit_interval
from unified.networks import build_network
from unified.networks.base import input_keys
from unified.networks.heads import make_actor

REPLAY_KEYS = (("next", "reward"), ("next", "done"), ("next", "terminated"))  # after each observation key's


@dataclass
class A2CConfig(AlgoConfig):
    name: str = "a2c"
    lr: float = positive(1e-3)
    steps_per_batch: int = positive(16)  # env steps per env per batch (on-policy: the n of n-step returns)
    lmbda: float = unit_interval(1.0)  # GAE lambda (on-policy); 1: n-step returns, < 1 trades variance for bias
    entropy_coeff: float = at_least(0, 0.0)  # entropy bonus weight
    critic_coeff: float = at_least(0, 0.5)  # value loss weight
    normalize_advantage: bool = False  # standardize advantages over each gradient step's transitions
    max_grad_norm: float = at_least(0, 0.5)
    replay: bool = False  # true: thesis Algorithm 3, minibatches sampled from a replay buffer (mlp/cnn)
    buffer_size: int = positive(100_000)  # replay: buffer capacity (transitions)
    batch_size: int = positive(50)  # replay: transitions per gradient step
    updates_per_batch: int = positive(4)  # replay: gradient steps after each collected batch
    learning_starts: int = at_least(0, 500)  # replay: frames of uniformly random actions before learning starts


@ALGORITHMS.register("a2c", config=A2CConfig)
class A2C(Algorithm):
    # accepts every network kind (Algorithm's defaults); network=lstm only with replay=false, checked in __init__
    # on-policy (the default) even with replay=true: that variant asks for the experiment's buffer
    # through replay_buffer_size(), which sees the config

    def __init__(self, cfg: A2CConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        if cfg.replay and self.recurrent:
            raise UserError(
                "algo=a2c algo.replay=true samples single transitions, which an LSTM cannot use; "
                "use network=mlp|cnn or algo.replay=false"
            )
        self.actor = make_actor(network_cfg, observation_shape, action_spec).to(device)
        self.critic = build_network(network_cfg, observation_shape, 1, "state_value").to(device)  # V(s)
        self.collect_policy = self.actor
        if cfg.replay:
            self.advantage = TD0Estimator(gamma=cfg.gamma, value_network=self.critic)
        else:
            # as in PPO: a recurrent critic's values come from whole sequences first (sequence_values)
            self.advantage = GAE(
                gamma=cfg.gamma,
                lmbda=cfg.lmbda,
                value_network=None if self.recurrent else self.critic,
                average_gae=False,
            )
        self.loss = A2CLoss(
            self.actor,
            self.critic,
            entropy_bonus=cfg.entropy_coeff > 0,
            entropy_coeff=cfg.entropy_coeff,
            critic_coeff=cfg.critic_coeff,
            loss_critic_type="l2",
        )
        self.optimizer = make_adam(self.loss.parameters(), cfg.lr)
        self.loss_keys = ["loss_objective", "loss_critic", *(["loss_entropy"] if cfg.entropy_coeff > 0 else [])]

    @property
    def init_random_frames(self) -> int:
        return self.cfg.learning_starts if self.cfg.replay else 0

    def modules(self):
        return {"actor": self.actor, "critic": self.critic}

    def optimizers(self):
        return {"optimizer": self.optimizer}

    def replay_buffer_size(self) -> int:
        return self.cfg.buffer_size if self.cfg.replay else 0

    def extra_state(self):
        return {"frames_seen": self.frames_seen}

    def load_extra_state(self, state):
        self.frames_seen = state.get("frames_seen", 0)

    def update(self, batch: TensorDictBase, replay_buffer=None) -> dict[str, float]:
        if not self.cfg.replay:
            return self._step(batch)
        keys = input_keys(self.observation_shape)
        replay_keys = (*keys, "action", *(("next", key) for key in keys), *REPLAY_KEYS)
        if not self.store_batch(batch, replay_buffer, replay_keys) or len(replay_buffer) < self.cfg.batch_size:
            # the same columns as a learning step (updates.csv takes its header from the first row)
            return dict.fromkeys([*self.loss_keys, "grad_norm"], float("nan"))
        return mean_logs([self._step(replay_buffer.sample()) for _ in range(self.cfg.updates_per_batch)])

    def _step(self, td: TensorDictBase) -> dict[str, float]:
        """One gradient step on `td`: a batch [num_envs, T] (on-policy) or a sampled minibatch [B]."""
        with torch.no_grad():
            if self.recurrent:
                sequence_values(self.critic, td)
            self.advantage(td)
        if self.cfg.normalize_advantage:
            adv = td["advantage"]
            td.set("advantage", (adv - adv.mean()) / (adv.std() + 1e-8))
        with set_recurrent_mode(self.recurrent):
            out = self.loss(td)
        loss = sum(out[k] for k in self.loss_keys)
        grad_norm = clip_and_step(loss, list(self.loss.parameters()), self.optimizer, self.cfg.max_grad_norm)
        return {**{k: float(out[k].detach()) for k in self.loss_keys}, "grad_norm": grad_norm}
