"""GAIL: generative adversarial imitation learning with PPO (Ho and Ermon, 2016; thesis Algorithm 7).

A discriminator D(s, a) in (0, 1) learns to tell the demonstrations (label 1) from the policy's
own (state, action) pairs (label 0), with TorchRL's `GAILLoss` (binary cross-entropy: D outputs
a probability, not a logit). The policy and its critic are PPO's (this class *is* ppo.py's PPO,
subclassed: same actor, critic, GAE and ClipPPOLoss), trained on the reward
r = -log(1 - D(s, a)) (thesis eq. 2.40) instead of the env's; computed as softplus(logit of D),
the same value without the log's overflow near D = 1.

As in the thesis, training starts with behaviour cloning of the actor on the dataset
(`bc_warmstart=true`, on the training clock, before the first batch is collected; imitation.py's BCLoss);
`algo.bc_warmstart=false` is the thesis's "GAIL w/o BC". The experiment's loop only ever sees
the env's true reward: the discriminator's reward goes into a shallow copy of each batch, so
metrics.csv, eval.csv and the summary measure GAIL by the task's reward, as the thesis does.

Discrete actions enter the discriminator one-hot; observations flattened (network=mlp only).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import MLP
from torchrl.objectives import GAILLoss

from unified.algorithms.base import ALGORITHMS, clip_and_step, make_adam
from unified.algorithms.imitation import (
    BCLossKind,
    DemonstrationSampler,
    bc_steps,
    epoch_steps,
    make_bc_loss,
    require_demonstrations,
)
from unified.algorithms.ppo import PPO, PPOConfig
from unified.common.specs import is_discrete, num_actions
from unified.config.settings import at_least, positive
from unified.networks.base import activation_class, flat_features, input_keys, is_dict_shape, resolve_network


@dataclass
class GAILConfig(PPOConfig):
    name: str = "gail"
    dataset: Optional[str] = None  # the demonstrations: a dataset folder written by mode=record, or its run folder
    disc_lr: float = positive(3e-4)  # discriminator Adam learning rate (thesis CartPole: 3e-4)
    disc_updates: int = positive(
        1
    )  # discriminator steps per collected batch (each: the batch vs as many demonstrations)
    disc_hidden: Optional[list[int]] = positive(
        None, high=65536, example=[64, 64]
    )  # discriminator hidden widths; None: network.hidden
    grad_penalty: bool = False  # GAILLoss's gradient penalty on mixed (state, action) pairs
    bc_warmstart: bool = True  # behaviour cloning of the actor first (false: the thesis's "GAIL w/o BC")
    bc_epochs: float = at_least(0, 10.0)  # warm start epochs over the dataset (thesis: 100)
    bc_batch_size: int = positive(256)  # thesis: 256
    bc_lr: float = positive(1e-3)  # thesis: 1e-4
    bc_loss: BCLossKind = BCLossKind.auto


class Discriminator(nn.Module):
    """D(s, a): an MLP on [flattened observation, action] ending in a sigmoid."""

    def __init__(self, obs_features: int, action_features: int, hidden: list[int], activation: type[nn.Module]):
        super().__init__()
        self.mlp = MLP(
            in_features=obs_features + action_features,
            out_features=1,
            num_cells=list(hidden),
            activation_class=activation,
        )

    def logits(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.mlp(torch.cat([observation, action], dim=-1))

    def forward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.logits(observation, action))


@ALGORITHMS.register("gail", config=GAILConfig)
class GAIL(PPO):
    # network=mlp only: the discriminator joins flat observations and actions
    accepts_recurrent = False
    accepts_image_input = False
    needs_demonstrations = True

    def __init__(self, cfg: GAILConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        self.demonstrations = require_demonstrations(cfg, observation_shape, action_spec, "gail")
        pairs = self.demonstrations.pairs(device, input_keys(observation_shape))  # dict observations: each key
        self.sampler = DemonstrationSampler(*pairs, action_spec, device)
        self.discrete = is_discrete(action_spec)
        self.n_actions = num_actions(action_spec)
        network_cfg = resolve_network(network_cfg, observation_shape)  # network=auto: the network it picks
        hidden = list(cfg.disc_hidden) if cfg.disc_hidden else list(network_cfg.hidden)
        self.discriminator = Discriminator(
            flat_features(observation_shape), self.n_actions, hidden, activation_class(network_cfg.activation)
        ).to(device)
        d_module = TensorDictModule(self.discriminator, in_keys=["observation", "action"], out_keys=["d_logits"])
        self.disc_loss = GAILLoss(d_module, use_grad_penalty=cfg.grad_penalty)
        self.disc_params = list(self.discriminator.parameters())
        self.disc_optimizer = make_adam(self.disc_params, cfg.disc_lr)
        self.warm_started = not cfg.bc_warmstart

    def modules(self):
        return {**super().modules(), "discriminator": self.discriminator}

    def optimizers(self):
        return {**super().optimizers(), "discriminator": self.disc_optimizer}

    def extra_state(self) -> dict:
        return {**super().extra_state(), "warm_started": self.warm_started}

    def load_extra_state(self, state: dict) -> None:
        super().load_extra_state(state)
        self.warm_started = bool(state.get("warm_started", self.warm_started))

    # ------------------------------------------------------------------ pieces (also used by the tests)
    def observations(self, td: TensorDictBase):
        """What `features` reads of a batch: its "observation", or dict observations' keys as a TensorDict."""
        if is_dict_shape(self.observation_shape):
            return td.select(*self.observation_shape)
        return td["observation"]

    def features(self, observation, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(flat float observation, float action: one-hot when discrete) as the discriminator reads them; dict
        observations (a TensorDict) flattened key by key and joined in the env's order."""
        if isinstance(observation, TensorDictBase):
            batch = tuple(observation.batch_size)
            obs = torch.cat([observation.get(key).reshape(*batch, -1) for key in self.observation_shape], -1).float()
        else:
            obs = observation.reshape(*observation.shape[: observation.ndim - len(self.observation_shape)], -1).float()
        if self.discrete:
            act = (
                action
                if action.shape[-1:] == (self.n_actions,) and action.ndim == obs.ndim
                else F.one_hot(action.long(), self.n_actions)
            )
            return obs, act.float()
        return obs, action.float()

    def probability(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """D(s, a): the probability that the pair is the demonstrator's."""
        return self.discriminator(*self.features(observation, action))

    def reward(self, observation: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """r = -log(1 - D(s, a)) (thesis eq. 2.40), as softplus(logit D): equal, and finite as D -> 1."""
        return F.softplus(self.discriminator.logits(*self.features(observation, action)))

    def discriminator_step(self, observation: torch.Tensor, action: torch.Tensor) -> float:
        """One GAILLoss step: the given policy pairs (label 0) against as many demonstrations (label 1)."""
        expert = self.sampler.sample(observation.shape[0])
        e_obs, e_act = self.features(self.observations(expert), expert["action"])
        p_obs, p_act = self.features(observation, action)
        td = TensorDict(
            {"observation": e_obs, "action": e_act, "collector_observation": p_obs, "collector_action": p_act},
            batch_size=[observation.shape[0]],
            device=self.device,
        )
        loss = self.disc_loss(td)["loss"]
        clip_and_step(loss, self.disc_params, self.disc_optimizer, self.cfg.max_grad_norm)
        return float(loss.detach())

    def warm_start(self) -> float:
        """Behaviour cloning of the actor on the demonstrations (thesis: 'Train initial policy with tau_E')."""
        cfg = self.cfg
        params = list(self.actor.parameters())
        steps = epoch_steps(len(self.sampler), cfg.bc_batch_size, cfg.bc_epochs)
        loss = bc_steps(
            self.sampler,
            make_bc_loss(self.actor, self.action_spec, cfg.bc_loss),
            params,
            make_adam(params, cfg.bc_lr),
            steps,
            cfg.bc_batch_size,
            cfg.max_grad_norm,
        )
        self.warm_started = True
        return loss

    # ------------------------------------------------------------------ the update
    def start(self) -> dict[str, float]:
        """The BC warm start, once, before the first batch is collected (the experiment calls it on the
        training clock; `update` runs it too if nobody did): Algorithm 7 trains the initial policy
        with tau_E before its loop, so the first interactions are the warm-started policy's."""
        return {} if self.warm_started else {"loss_bc": self.warm_start()}

    def update(self, batch: TensorDictBase, replay_buffer=None) -> dict[str, float]:
        logs = self.start()
        flat = batch.reshape(-1)
        obs, act = self.observations(flat), flat["action"]
        logs["loss_discriminator"] = (
            sum(self.discriminator_step(obs, act) for _ in range(self.cfg.disc_updates)) / self.cfg.disc_updates
        )
        with torch.no_grad():
            reward = self.reward(self.observations(batch), batch["action"])  # [num_envs, T, 1]
            expert = self.sampler.sample(min(len(self.sampler), flat.shape[0]))
            logs["d_demonstrations"] = float(self.probability(self.observations(expert), expert["action"]).mean())
            logs["d_policy"] = float((-torch.expm1(-reward)).mean())  # D = 1 - exp(-r)
        learn = batch.clone(False)  # a shallow copy: the loop's batch keeps the env's reward for the metrics
        learn.set(("next", "reward"), reward.reshape(batch["next", "reward"].shape).to(batch["next", "reward"].dtype))
        logs.update(super().update(learn))
        logs["gail_reward"] = float(reward.mean())
        return logs
