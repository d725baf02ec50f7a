"""Hand-written stand-ins for stock modules on the acting path, swapped in by unified.fast.accelerate.

Each computes what the module it replaces computes, from the same parameters and the same random
draws (tests/fast/ compares each pair):
  - `StepLSTMModule` for TorchRL's `LSTMModule` (the one-step path of collection and evaluation);
  - `CategoricalSampler` for acting with a `ProbabilisticActor` over a Categorical (`categorical_policy`);
  - `TanhNormalSampler` for the exploring draw of a `ProbabilisticActor` over a TanhNormal;
  - `EGreedyQPolicy` for DQN's acting, a `QValueActor` followed by an `EGreedyModule`;
  - `GaussianNoisePolicy` for TD3's acting, a deterministic actor followed by an `AdditiveGaussianModule`;
  - `OUNoiseStep` for DDPG's `EpisodicOUNoise` step;
  - `FramePool` for `nn.AvgPool2d` on frames (the CNN encoders' `downsample`), in a `PooledConvEncoder`.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.data import Composite
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import LSTMModule
from torchrl.modules.distributions.continuous import safetanh_noeps

from unified.algorithms.ddpg import EpisodicOUNoise
from unified.networks.cnn import ConvEncoder

LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))


class StepLSTMModule(LSTMModule):
    """TorchRL's LSTMModule, its one-step path on plain tensors (relies on its `lstm`, `recurrent_mode`, key order):
    the stock step reshapes and pads the tensordict."""

    @classmethod
    def adopt(cls, module: LSTMModule) -> None:
        module.__class__ = cls  # the same parameters and keys: only the one-step forward differs

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.recurrent_mode:  # training on sequences: LSTMModule's own path
            return super().forward(tensordict)
        # one step: the states of the envs whose episode starts here (is_init) zeroed, one nn.LSTM
        # step, the new states written to ("next", ...), as LSTMModule's step does
        x_key, h_key, c_key, init_key = self.in_keys
        batch, lstm = tensordict.shape, self.lstm
        n, layers, size = batch.numel(), lstm.num_layers, lstm.hidden_size
        x = tensordict.get(x_key)
        h, c = tensordict.get(h_key, None), tensordict.get(c_key, None)
        if h is None:
            h = c = x.new_zeros(layers, n, size)
        else:  # [*batch, layers, size] -> nn.LSTM's [layers, N, size], zeroed where a new episode starts
            fresh = tensordict.get(init_key).reshape(n, 1, 1)
            h = torch.where(fresh, 0.0, h.reshape(n, layers, size)).transpose(0, 1).contiguous()
            c = torch.where(fresh, 0.0, c.reshape(n, layers, size)).transpose(0, 1).contiguous()
        y, (h, c) = lstm(x.reshape(n, 1, x.shape[-1]), (h, c))
        out_y, out_h, out_c = self.out_keys
        tensordict.set(out_y, y.reshape(*batch, size))
        tensordict.set(out_h, h.transpose(0, 1).reshape(*batch, layers, size))
        tensordict.set(out_c, c.transpose(0, 1).reshape(*batch, layers, size))
        return tensordict


class CategoricalSampler(nn.Module):
    """A Categorical ProbabilisticActor's acting in one module (relies on Categorical.sample's multinomial draw,
    `exploration_type()`): no distribution plumbing."""

    def __init__(self, logits_net: nn.Module):
        super().__init__()
        self.logits_net = logits_net

    def forward(self, observation: torch.Tensor):
        """(logits, action, its log-prob): a draw as Categorical.sample makes it (so a seed gives the
        same actions), the greedy action under ExplorationType.DETERMINISTIC or MODE (evaluation)."""
        logits = self.logits_net(observation)
        log_probs = torch.log_softmax(logits, -1)
        flat = log_probs.reshape(-1, log_probs.shape[-1])
        if exploration_type() in (ExplorationType.DETERMINISTIC, ExplorationType.MODE):
            action = flat.argmax(-1, keepdim=True)
        else:
            action = torch.multinomial(torch.softmax(logits.reshape(flat.shape), -1), 1, True)
        log_prob = flat.gather(-1, action).reshape(log_probs.shape[:-1])
        return logits, action.reshape(log_probs.shape[:-1]), log_prob


def _plain_module(module: TensorDictModule) -> nn.Module:
    """The nn.Module of a chain of one-input, one-output TensorDict modules."""
    if isinstance(module, TensorDictSequential):
        return nn.Sequential(*(_plain_module(m) for m in module.module))
    return module.module


def categorical_policy(actor) -> TensorDictModule:
    """A Categorical actor's acting as one CategoricalSampler over its logits network (one network, or a trunk
    and a head): shared parameters, so training the actor trains it too."""
    net = actor.params_net
    return TensorDictModule(
        CategoricalSampler(_plain_module(net)),
        in_keys=list(net.in_keys),
        out_keys=["logits", "action", "action_log_prob"],
    )


class TanhNormalSampler(TensorDictModuleBase):
    """A TanhNormal ProbabilisticActor's exploring draw (ExplorationType.RANDOM) on plain tensors (relies
    on TanhNormal.rsample_and_log_prob's order of operations, SafeTanhTransform's `safetanh_noeps`, and the
    actor's parts: its network writing "actor_params", then a NormalParamExtractor): TorchRL builds the
    distribution and its transforms on every call. Under any other exploration type the actor itself acts.

    It writes the keys the actor writes, from the same parameters (`actor`'s own modules) and the same
    standard-normal draw: pre = loc + eps * scale, action = tanh(pre) (then scaled into the action bounds
    when they are not [-1, 1]), log-prob = the Normal's at pre minus the transforms' log-Jacobians."""

    def __init__(self, actor, low: torch.Tensor, high: torch.Tensor):
        super().__init__()
        self.actor = actor
        self.in_keys, self.out_keys = list(actor.in_keys), list(actor.out_keys)
        params = actor.params_net.module
        self._parts = (params[0].module, params[1].module)  # a tuple: the actor's modules, not registered twice
        self.register_buffer("action_mid", (high + low) / 2)
        self.register_buffer("action_half_range", (high - low) / 2)
        self.affine = bool((low != -1).any() or (high != 1).any())

    @staticmethod
    def takes(actor) -> bool:
        """Whether `actor` is made of the parts this writes out (a network to "actor_params", then loc and scale)."""
        params = getattr(actor, "params_net", None)
        return (
            getattr(actor, "discrete", True) is False
            and len(getattr(params, "module", ())) == 2
            and list(params.module[0].out_keys) == ["actor_params"]
            and list(actor.out_keys) == ["actor_params", "loc", "scale", "action", "action_log_prob"]
        )

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if (exploration_type() or self.actor.default_interaction_type) is not ExplorationType.RANDOM:
            return self.actor(tensordict)
        net, split = self._parts
        params = net(tensordict.get(self.in_keys[0]))
        loc, scale = split(params)
        eps = torch.empty(loc.shape, dtype=loc.dtype, device=loc.device).normal_()  # Normal.rsample's draw
        pre = loc + eps * scale
        squashed = safetanh_noeps(pre)
        log_jacobian = 2.0 * (math.log(2.0) - pre - F.softplus(-2.0 * pre))  # TanhTransform's
        if self.affine:
            half = self.action_half_range
            action, log_jacobian = self.action_mid + half * squashed, log_jacobian + half.abs().log().expand_as(pre)
        else:
            action = squashed
        log_prob = (-((pre - loc) ** 2) / (2 * scale**2) - scale.log() - LOG_SQRT_2PI).sum(-1) - log_jacobian.sum(-1)
        for key, value in zip(self.out_keys, (params, loc, scale, action, log_prob)):
            tensordict.set(key, value)
        return tensordict


class EGreedyQPolicy(TensorDictModuleBase):
    """A QValueActor (categorical actions) then an EGreedyModule, on plain tensors (relies on QValueModule's
    argmax and EGreedyModule's draws in its order: torch.rand over the batch, then its spec's rand, and
    its `eps`): the stock pair runs two TensorDict modules and expands the spec on every call."""

    def __init__(self, qnet, egreedy):
        super().__init__()
        self.qnet, self.egreedy = qnet, egreedy
        self.in_keys, self.out_keys = list(qnet.in_keys), ["action", "action_value", "chosen_action_value"]
        self._net = (qnet.module[0].module,)  # a tuple: the Q-network is qnet's, not registered twice
        self._specs: dict = {}  # the action spec expanded to each batch shape seen

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        values = self._net[0](tensordict.get(self.in_keys[0]))
        action = values.argmax(-1)
        chosen = values.gather(-1, action.unsqueeze(-1))
        if exploration_type() in (ExplorationType.RANDOM, None):  # EGreedyModule explores there
            explore = torch.rand(tensordict.shape, device=self.egreedy.eps.device) < self.egreedy.eps
            spec = self._specs.get(action.shape)
            if spec is None:
                spec = self.egreedy.spec
                spec = spec[self.egreedy.action_key] if isinstance(spec, Composite) else spec
                spec = self._specs[action.shape] = spec if spec.shape == action.shape else spec.expand(action.shape)
            action = torch.where(explore, spec.rand(), action)
        for key, value in zip(self.out_keys, (action, values, chosen)):
            tensordict.set(key, value)
        return tensordict


class OUNoiseStep(EpisodicOUNoise):
    """DDPG's EpisodicOUNoise with the common case's step written out (`forward`)."""

    @classmethod
    def adopt(cls, module: EpisodicOUNoise) -> None:
        module.__class__ = cls  # the same buffers and process: only the step differs

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """TorchRL's OU step (its formula, its random draw, its clamp to the action spec), written
        out for the common case: one plain action key, the process state present (the primer's),
        and `is_init` shaped like the batch (relies on its `ou` process's fields: `noise_key`, `x0`,
        `theta`, `mu`, `dt`, `current_sigma`). TorchRL's generic add_sample (nested keys, shape
        checks, clones) and its safe-action hook cost more than the actor's MLP on every frame DDPG
        collects. Other cases go to TorchRL's."""
        ou = self.ou
        noise, steps = tensordict.get(ou.noise_key, None), tensordict.get(ou.steps_key, None)
        is_init = tensordict.get(self.is_init_key, None)
        action = tensordict.get(ou.key, None) if isinstance(ou.key, str) else None
        if (
            noise is None
            or steps is None
            or action is None
            or is_init is None
            or is_init.shape != steps.shape + (1,)
            or noise.shape != action.shape
            or action.ndim != steps.ndim + 1
        ):
            return super().forward(tensordict)  # TorchRL's step and the clamp
        if exploration_type() not in (ExplorationType.RANDOM, None):  # no noise; the clamp still applies
            return tensordict.set(ou.key, self._clamp(action))
        noise = noise.masked_fill(is_init, 0.0)  # a new episode: the process starts again
        steps = steps.masked_fill(is_init.squeeze(-1), 0)
        prev = noise + ou.x0
        noise = (
            prev
            + ou.theta * (ou.mu - prev) * ou.dt
            + ou.current_sigma(steps.unsqueeze(-1).expand_as(prev)) * np.sqrt(ou.dt) * torch.randn_like(prev)
        )
        tensordict.set(ou.noise_key, noise - ou.x0)
        tensordict.set(ou.key, self._clamp(action + self.eps * noise))
        tensordict.set(ou.steps_key, steps + 1)
        return tensordict


class GaussianNoisePolicy(TensorDictModuleBase):
    """A deterministic actor (unified.networks.critics.make_deterministic_actor: an MLP, then TanhModule) followed by an
    AdditiveGaussianModule, on plain tensors (relies on the module's draw: torch.normal over its mean and std expanded
    to the action's shape, times its sigma, then its spec's project; and TanhModule's squash, as
    unified.networks.critics.squash_action writes it out): the stock pair runs two TensorDict sequences per call."""

    def __init__(self, actor, noise):
        super().__init__()
        self.actor, self.noise = actor, noise
        self.in_keys, self.out_keys = list(actor.in_keys), list(actor.out_keys)
        self._spec = noise.spec[noise.action_key]

    @staticmethod
    def takes(policy) -> bool:
        from torchrl.modules import AdditiveGaussianModule, TanhModule

        if type(policy) is not TensorDictSequential or len(policy.module) != 2:
            return False
        actor, noise = policy.module
        return (
            type(noise) is AdditiveGaussianModule
            and noise.action_key == "action"
            and type(actor) is TensorDictSequential
            and len(actor.module) == 2
            and type(actor.module[1]) is TanhModule
            and list(actor.out_keys) == ["action_preactivation", "action"]
        )

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        from unified.networks.critics import squash_action

        net, squash = self.actor.module
        preactivation = net.module(tensordict.get(self.in_keys[0]))
        action = squash_action(squash, preactivation)
        if exploration_type() in (ExplorationType.RANDOM, None):  # AdditiveGaussianModule explores there
            noise = self.noise
            draw = torch.normal(mean=noise.mean.expand(action.shape), std=noise.std.expand(action.shape))
            action = self._spec.project(action + draw * noise.sigma)
        tensordict.set("action_preactivation", preactivation)
        return tensordict.set("action", action)


class FramePool(nn.Module):
    """nn.AvgPool2d(k) on frames from k * k strided slices, uint8 scaled after pooling (no internals): AvgPool2d's
    CPU path is slow on few-channel frames."""

    def __init__(self, k: int):
        super().__init__()
        self.k = k

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        # kernel = stride = k; rows and columns that do not fill a k x k block are dropped, as
        # AvgPool2d does; the sums of uint8 values are exact in float32, so / 255 can come last
        k = self.k
        scale = 1.0 / (k * k) / (255.0 if frames.dtype == torch.uint8 else 1.0)
        x = frames.float()
        x = x[..., : x.shape[-2] // k * k, : x.shape[-1] // k * k]
        rows = x[..., 0::k, :]
        for i in range(1, k):
            rows = rows + x[..., i::k, :]
        out = rows[..., 0::k]
        for j in range(1, k):
            out = out + rows[..., j::k]
        return out.mul_(scale)

    def extra_repr(self) -> str:
        return f"kernel_size={self.k}, stride={self.k}"


class PooledConvEncoder(ConvEncoder):
    """A ConvEncoder whose nn.AvgPool2d on frames is FramePool, which takes the uint8 frames itself: no float copy
    of the full-size frames before the pooling (nothing internal)."""

    @staticmethod
    def takes(encoder: ConvEncoder) -> bool:
        return len(encoder.convs) > 0 and type(encoder.convs[0]) is nn.AvgPool2d

    @classmethod
    def adopt(cls, encoder: ConvEncoder) -> None:
        size = encoder.convs[0].kernel_size
        encoder.convs[0] = FramePool(int(size if isinstance(size, int) else size[0]))
        encoder.__class__ = cls

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        batch = pixels.shape[:-3]
        return self.convs(pixels.reshape(-1, *pixels.shape[-3:])).reshape(*batch, -1)  # FramePool converts and scales
