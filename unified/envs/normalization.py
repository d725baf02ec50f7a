"""env.normalize_obs / env.normalize_reward: running statistics as SB3's VecNormalize keeps them.

Hand-written because TorchRL's VecNormV2 normalises each reward by the rewards' own running
statistics (SB3 divides by the running std of the discounted returns) and keeps its statistics in a
TensorDict attribute rather than module buffers; this transform's statistics are plain buffers, so
`unified.envs.base.env_state` saves them as tensors (no pickle) and resume restores them exactly.

Observations: clip((x - mean) / sqrt(var + eps), -clip, clip), the statistics updated with every step's
next observations. Rewards: r / sqrt(var(returns) + eps) clipped, where returns = returns * gamma + r,
reset when an episode ends; the env's own reward stays under RAW_REWARD (metrics read it) and its own
observation under RAW_OBSERVATION (datasets record it; replay buffers leave it out).
A frozen transform never updates and leaves rewards as the env gave them (RAW_REWARD still written); one
built with `source` is frozen and reads that transform's statistics (the eval env and replays read the
training env's).
"""

from __future__ import annotations

from typing import Optional

import torch
from torchrl.data import Unbounded
from torchrl.envs import Transform

RAW_REWARD = "raw_reward"  # the env's own reward, next to the normalised one the losses read
RAW_OBSERVATION = "raw_observation"  # the env's own observation: what datasets record and exported policies are fed
CLIP_OBSERVATION = 10.0
CLIP_REWARD = 10.0
EPSILON = 1e-8
INITIAL_COUNT = 1e-4  # SB3's RunningMeanStd starts from this count (mean 0, var 1)
STATISTICS = ("obs_mean", "obs_var", "obs_count", "return_mean", "return_var", "return_count", "returns")


def _update(mean: torch.Tensor, var: torch.Tensor, count: torch.Tensor, batch: torch.Tensor) -> None:
    """Chan et al.'s parallel mean/variance update (SB3's RunningMeanStd), in place."""
    batch_mean, batch_var, batch_count = batch.mean(0), batch.var(0, unbiased=False), batch.shape[0]
    delta = batch_mean - mean
    total = count + batch_count
    new_var = (var * count + batch_var * batch_count + delta.square() * count * batch_count / total) / total
    mean.add_(delta * batch_count / total)
    var.copy_(new_var)
    count.copy_(total)


class Normalization(Transform):
    def __init__(
        self,
        observation_shape: tuple[int, ...],
        num_envs: int,
        normalize_obs: bool,
        normalize_reward: bool,
        gamma: float,
        source: Optional["Normalization"] = None,
    ):
        super().__init__(in_keys=["observation"], out_keys=["observation"])
        self.observation_shape, self.num_envs, self.gamma = tuple(observation_shape), num_envs, float(gamma)
        self.normalize_obs = normalize_obs
        self.normalize_reward = normalize_reward and source is None
        self.frozen = source is not None
        self._source = [source]  # in a list: not a submodule, its buffers are not this env's state
        if source is None:
            double = torch.float64
            self.register_buffer("obs_mean", torch.zeros(self.observation_shape, dtype=double))
            self.register_buffer("obs_var", torch.ones(self.observation_shape, dtype=double))
            self.register_buffer("obs_count", torch.tensor(INITIAL_COUNT, dtype=double))
            self.register_buffer("return_mean", torch.zeros((), dtype=double))
            self.register_buffer("return_var", torch.ones((), dtype=double))
            self.register_buffer("return_count", torch.tensor(INITIAL_COUNT, dtype=double))
            self.register_buffer("returns", torch.zeros(num_envs, dtype=double))

    @property
    def statistics(self) -> "Normalization":
        return self._source[0] or self

    def freeze(self) -> None:
        """mode=eval / record: the saved statistics as they are, and the env's own rewards."""
        self.frozen = True  # rewards then pass as the env gave them (RAW_REWARD stays, as its spec says)

    def statistics_state(self) -> dict[str, torch.Tensor]:
        return {name: getattr(self.statistics, name).detach().cpu().clone() for name in STATISTICS}

    def load_statistics_state(self, state: dict) -> None:
        for name in STATISTICS:
            current = getattr(self.statistics, name)
            if name == "returns" and current.shape != state[name].shape:
                continue  # per training env; export and replays build one env copy, whose returns are never read
            current.copy_(state[name])

    def loc_scale(self) -> tuple[torch.Tensor, torch.Tensor]:
        """The float32 (loc, scale) observations are normalised with: (x - loc) / scale, then clipped."""
        stats = self.statistics
        return stats.obs_mean.float(), (stats.obs_var + EPSILON).sqrt().float()

    def _normalized(self, observation: torch.Tensor) -> torch.Tensor:
        loc, scale = self.loc_scale()
        return ((observation.float() - loc.to(observation.device)) / scale.to(observation.device)).clamp(
            -CLIP_OBSERVATION, CLIP_OBSERVATION
        )

    def _reset(self, tensordict, tensordict_reset):
        if self.normalize_obs:
            tensordict_reset.set(RAW_OBSERVATION, tensordict_reset.get("observation").clone())
        if self.normalize_obs:
            tensordict_reset.set("observation", self._normalized(tensordict_reset.get("observation")))
        if self.normalize_reward:  # an observation entry by its spec: a reset carries one too
            shape = (*tensordict_reset.batch_size, 1)
            tensordict_reset.set(RAW_REWARD, torch.zeros(shape, dtype=torch.float32, device=tensordict_reset.device))
        return tensordict_reset

    def _step(self, tensordict, next_tensordict):
        stats = self.statistics
        if self.normalize_obs:
            observation = next_tensordict.get("observation")
            next_tensordict.set(RAW_OBSERVATION, observation.clone())
            if not self.frozen:
                batch = observation.reshape(-1, *self.observation_shape).to(stats.obs_mean)
                _update(stats.obs_mean, stats.obs_var, stats.obs_count, batch)
            next_tensordict.set("observation", self._normalized(observation))
        if self.normalize_reward:
            reward = next_tensordict.get("reward")
            next_tensordict.set(RAW_REWARD, reward.clone())
            if not self.frozen:
                stats.returns.mul_(self.gamma).add_(reward.reshape(stats.returns.shape).to(stats.returns))
                _update(stats.return_mean, stats.return_var, stats.return_count, stats.returns)
                scale = (stats.return_var + EPSILON).sqrt()
                next_tensordict.set("reward", (reward / scale.to(reward)).clamp(-CLIP_REWARD, CLIP_REWARD))
                done = next_tensordict.get("done").reshape(stats.returns.shape)
                stats.returns.masked_fill_(done, 0.0)
        return next_tensordict

    def transform_observation_spec(self, observation_spec):
        if self.normalize_obs:
            spec = observation_spec["observation"]
            observation_spec["observation"] = Unbounded(shape=spec.shape, dtype=torch.float32, device=spec.device)
            observation_spec[RAW_OBSERVATION] = spec.clone()
        if self.normalize_reward:
            batch = observation_spec.shape
            observation_spec[RAW_REWARD] = Unbounded(
                shape=(*batch, 1), dtype=torch.float32, device=observation_spec.device
            )
        return observation_spec
