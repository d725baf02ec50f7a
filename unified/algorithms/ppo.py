"""PPO with the clipped surrogate objective and GAE.

Schulman et al., "Proximal Policy Optimization Algorithms", 2017; GAE: Schulman et al., 2015.
TorchRL pieces: `ClipPPOLoss`, `GAE`, `ProbabilisticActor` (Categorical for discrete actions,
TanhNormal bounded by the action spec for continuous ones: unified.networks.heads.make_actor),
`ValueOperator`. Thesis Algorithm 5 (section 3.3) is this with one env; here several envs feed each batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from torchrl.modules import set_recurrent_mode
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from unified.algorithms.base import ALGORITHMS, AlgoConfig, Algorithm, clip_and_step, make_adam, sequence_values
from unified.config.settings import at_least, positive, unit_interval
from unified.networks import build_network
from unified.networks.heads import make_actor, make_shared_actor_critic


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


@ALGORITHMS.register("ppo", config=PPOConfig)
class PPO(Algorithm):
    def __init__(self, cfg: PPOConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        if cfg.shared_network:
            self.actor, self.critic, loss_critic = make_shared_actor_critic(
                network_cfg, observation_shape, action_spec, device
            )
        else:
            self.actor = make_actor(network_cfg, observation_shape, action_spec).to(device)
            self.critic = loss_critic = build_network(network_cfg, observation_shape, 1, "state_value").to(
                device
            )  # V(s)
        self.collect_policy = self.actor
        # A recurrent critic's values are computed on whole sequences first (GAE's vmap over
        # (state, next state) cannot run an LSTM); GAE without a value network then reads them.
        self.advantage = GAE(
            gamma=cfg.gamma, lmbda=cfg.lmbda, value_network=None if self.recurrent else self.critic, average_gae=False
        )
        self.loss = ClipPPOLoss(
            self.actor,
            loss_critic,
            clip_epsilon=cfg.clip_epsilon,
            entropy_bonus=cfg.entropy_coeff > 0,
            entropy_coeff=cfg.entropy_coeff,
            critic_coeff=cfg.critic_coeff,
            normalize_advantage=cfg.normalize_advantage,
            loss_critic_type="l2",
            # no target networks here, so the modules are called directly: no functional parameter
            # swap (and no explained variance, which is not logged) in each gradient step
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
                sequence_values(self.critic, batch)
            self.advantage(batch)
        logs = {"loss_objective": 0.0, "loss_critic": 0.0, "loss_entropy": 0.0}
        n_updates = 0
        params = list(self.loss.parameters())
        for _ in range(cfg.epochs):
            for minibatch in self._minibatches(batch):
                with set_recurrent_mode(self.recurrent):
                    out = self.loss(minibatch)
                loss = (
                    out["loss_objective"]
                    + out["loss_critic"]
                    + out.get("loss_entropy", torch.zeros((), device=self.device))
                )
                clip_and_step(loss, params, self.optimizer, cfg.max_grad_norm)
                for k in logs:
                    if k in out.keys():
                        logs[k] += float(out[k].detach())
                n_updates += 1
        return {k: v / n_updates for k, v in logs.items()}

    def _loss_inputs(self) -> list:
        """The batch entries ClipPPOLoss reads: the actor's and the critic's inputs, the action, its log-prob, the
        advantage and the value target."""
        keys = self.loss.tensor_keys
        return list(
            dict.fromkeys(
                [
                    *self.actor.in_keys,
                    *self.critic.in_keys,
                    keys.action,
                    keys.sample_log_prob,
                    keys.advantage,
                    keys.value_target,
                ]
            )
        )

    def _minibatches(self, batch: TensorDictBase):
        """Random minibatches; sequences (the env dim) are kept whole for a recurrent net."""
        if self.recurrent:
            order = torch.randperm(batch.shape[0], device=batch.device)
            for idx in order.chunk(min(self.cfg.minibatches, batch.shape[0])):
                yield batch[idx]
        else:
            flat = batch.reshape(-1).select(*self._loss_inputs(), strict=False)  # index only what the loss reads
            order = torch.randperm(flat.shape[0], device=flat.device)
            for idx in order.chunk(self.cfg.minibatches):
                yield flat[idx]
