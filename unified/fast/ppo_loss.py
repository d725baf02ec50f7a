"""TorchRL's ClipPPOLoss with its forward on plain tensors: `FastClipPPOLoss`.

The stock forward clones the minibatch's TensorDict, runs the actor's TensorDict modules into it, builds a
torch Distribution (for a TanhNormal: a transformed distribution, its transforms and their inverses), writes
its outputs to a TensorDict and reduces each loss in another, through the loss-mask machinery. This one runs the same
modules' plain `nn.Module`s on tensors, in the same order, with the same formulas:

  - advantage normalisation per minibatch, as torchrl's `_standardize`: (A - mean) / std.clamp_min(eps),
    std unbiased, eps = float32 resolution (1e-6), only when the minibatch has more than one element;
  - log-probability of the stored action: Categorical over normalised logits (logits - logsumexp), or
    TanhNormal at the pre-tanh value the stock inverse gives (the action mapped back from the bounds,
    clamped to +-(1 - resolution), atanh), minus the tanh (and affine) log-Jacobian;
  - the clipped surrogate (the min of the two gains via stack/min, as stock, so ties route gradients alike),
    clip_fraction, kl_approx, ESS, max_ratio, mean_ratio;
  - entropy: Categorical's closed form; for TanhNormal (no closed form) stock's Monte Carlo estimate from
    `samples_mc_entropy` reparameterised draws of the base Normal, the same single `normal_()` call;
  - the critic's distance loss times critic_coeff (and explained variance if asked for).
Random draws come in stock's order: the actor's modules (dropout), the entropy draw, the critic's modules.

`FastClipPPOLoss.takes(loss)` says whether a built ClipPPOLoss is one this reproduces (non-functional, no
proximal actor, value clipping, importance cap, ValueNorm or per-head entropy coefficients, mean reduction;
an actor of plain TensorDictModules ending in a Categorical or TanhNormal, a critic of plain TensorDictModules:
unified's separate and shared-trunk networks; an LSTM's modules are refused). `FastClipPPOLoss.adopt(loss)`
turns such a loss into this class in place: the same modules, parameters and state_dict keys. At call time a
minibatch this does not cover (no advantage yet, a loss mask or "shifted_valid", unexpected shapes, a
keyword call) goes to ClipPPOLoss.forward itself. `minibatch_keys()` names the entries forward reads, for an
update to select before indexing a batch into minibatches; `diagnostics = False` on an instance leaves out the
logging-only entries (clip_fraction, kl_approx, ESS, max_ratio, mean_ratio). tests/fast/test_ppo_loss.py
compares all this with ClipPPOLoss; scripts/bench_ppo_update.py times it.

Internals of torchrl / tensordict relied on (listed in unified.fast.internals with the versions tested):
`PPOLoss._entropy_coeff_map` (a per-head entropy mapping is refused) and `TensorDictModule._kwargs` (a module
called with keyword inputs is refused). Everything else is public:
loss attributes and buffers, `tensor_keys`, `loss_mask_key` with `AUTO_LOSS_MASK_KEYS`, the actor's
`det_part` and `dist_keys`, `distance_loss`.
"""

from __future__ import annotations

import math
from typing import Optional

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import (
    ProbabilisticTensorDictModule,
    ProbabilisticTensorDictSequential,
    TensorDictModule,
    TensorDictSequential,
)
from torch.distributions import Categorical
from torchrl.modules import TanhNormal
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.common import AUTO_LOSS_MASK_KEYS
from torchrl.objectives.utils import distance_loss

LOG_SQRT_2PI = math.log(math.sqrt(2 * math.pi))  # torch's Normal.log_prob constant
LOG_2 = math.log(2.0)  # torch's TanhTransform.log_abs_det_jacobian constant
CRITIC_LOSSES = ("l2", "l1", "smooth_l1")  # distance_loss's


class Leaf:
    """One TensorDictModule of a chain as a plain call: its nn.Module, the keys it reads and those it writes."""

    __slots__ = ("module", "in_keys", "out_keys")

    def __init__(self, node: TensorDictModule):
        self.module, self.in_keys, self.out_keys = node.module, tuple(node.in_keys), tuple(node.out_keys)


def leaves_of(node) -> Optional[list[Leaf]]:
    """The TensorDictModules a chain calls, in order, as `Leaf`s; None if a part of it is not a plain
    TensorDictModule (one `module(*inputs)` call writing every out key to the same tensordict) or a plain
    TensorDictSequential of such (every out key kept, no partial tolerance)."""
    if not isinstance(node, TensorDictSequential):  # (a TensorDictSequential is a TensorDictModule too)
        plain = (
            isinstance(node, TensorDictModule)
            and type(node).forward is TensorDictModule.forward
            and node.inplace is True
            and node.method is None
            and not node.method_kwargs
            and getattr(node, "_kwargs", None) is None
        )
        return [Leaf(node)] if plain and isinstance(node.module, torch.nn.Module) else None
    if (
        isinstance(node, ProbabilisticTensorDictSequential)
        or type(node).forward is not TensorDictSequential.forward
        or node.partial_tolerant
        or node.inplace not in (None, True)
    ):
        return None
    children = node.module.values() if isinstance(node.module, torch.nn.ModuleDict) else list(node.module)
    leaves = []
    for child in children:
        part = leaves_of(child)
        if part is None:
            return None
        leaves += part
    written = {key for leaf in leaves for key in leaf.out_keys}
    return leaves if set(node.out_keys) == written else None  # selected_out_keys would hide intermediate keys


def run_leaves(leaves: list[Leaf], tensordict: TensorDictBase, written: dict) -> dict:
    """Calls each leaf on tensors read from `written` (what earlier leaves wrote) or else from `tensordict`,
    adding its outputs to `written`, as the TensorDict modules would on the loss's shallow clone of the input."""
    for leaf in leaves:
        inputs = [written[key] if key in written else tensordict.get(key) for key in leaf.in_keys]
        out = leaf.module(*inputs)
        for key, value in zip(leaf.out_keys, out if isinstance(out, tuple) else (out,)):
            if key != "_":
                written[key] = value
    return written


def standardize(advantage: torch.Tensor) -> torch.Tensor:
    """torchrl._utils._standardize without excluded dims: (A - mean) / unbiased std clamped at float32 resolution."""
    return (advantage - advantage.mean()) / advantage.std().clamp_min(torch.finfo(torch.float).resolution)


def tanh_log_jacobian(pre: torch.Tensor) -> torch.Tensor:
    """log |d tanh(x) / dx| elementwise, TanhTransform's stable formula."""
    return 2.0 * (LOG_2 - pre - F.softplus(-2.0 * pre))


def normal_log_prob(value: torch.Tensor, loc: torch.Tensor, scale: torch.Tensor) -> torch.Tensor:
    """torch's Normal.log_prob, elementwise, in its order of operations."""
    return -((value - loc) ** 2) / (2 * scale**2) - scale.log() - LOG_SQRT_2PI


def options_taken(loss: ClipPPOLoss) -> bool:
    """Whether the loss's options are ones forward reproduces: parameters used directly (no functional swap, no
    proximal actor), no value clipping, importance cap, ValueNorm, excluded normalisation dims or per-head entropy
    coefficients, mean reduction, one action and log-prob key."""
    keys = loss.tensor_keys
    return not (
        loss.functional
        or loss.delay_actor
        or loss.separate_losses
        or loss.clip_value is not None
        or loss.max_importance_ratio is not None
        or loss.advantage_norm is not None
        or len(loss.normalize_advantage_exclude_dims)
        or loss.reduction != "mean"
        or getattr(loss, "_entropy_coeff_map", None) is not None
        or loss.loss_critic_type not in CRITIC_LOSSES
        or loss.samples_mc_entropy < 1
        or not all(isinstance(getattr(keys, k), (str, tuple)) for k in ("action", "sample_log_prob"))
    )


def distribution_of(dist_module: ProbabilisticTensorDictModule) -> tuple[Optional[str], Optional[tuple]]:
    """("categorical", None) for a torch Categorical over "logits"; ("tanh_normal", (low, high)) for a TanhNormal
    over "loc" and "scale" with at most its bounds given; (None, None) for anything else."""
    dist_keys, kwargs = list(dist_module.dist_keys), dict(dist_module.distribution_kwargs)
    if dist_module.distribution_class is Categorical and dist_keys == ["logits"] and not kwargs:
        return "categorical", None
    if (
        dist_module.distribution_class is TanhNormal
        and dist_keys == ["loc", "scale"]
        and set(kwargs) <= {"low", "high"}
    ):
        low, high = (torch.as_tensor(kwargs.get(name, default)) for name, default in (("low", -1.0), ("high", 1.0)))
        return ("tanh_normal", (low, high)) if bool((high > low).all()) else (None, None)
    return None, None


class FastClipPPOLoss(ClipPPOLoss):
    """ClipPPOLoss with forward on plain tensors (see the module docstring); build a ClipPPOLoss, then `adopt` it."""

    # False (set on an instance): forward leaves out stock's logging-only entries (clip_fraction, kl_approx, ESS,
    # max_ratio, mean_ratio), for an update that reads only the loss terms; the losses and gradients are the same
    diagnostics: bool = True

    @staticmethod
    def takes(loss: ClipPPOLoss) -> bool:
        """Whether the fast forward reproduces this loss's configuration (else the stock class should run)."""
        return type(loss) in (ClipPPOLoss, FastClipPPOLoss) and FastClipPPOLoss._plan(loss) is not None

    @classmethod
    def adopt(cls, loss: ClipPPOLoss) -> None:
        """Turns `loss` (one `takes` accepts) into this class in place: its modules, parameters and state_dict
        stay; the plan of plain calls is kept in its __dict__ (no new modules, buffers or keys)."""
        plan = cls._plan(loss)
        if type(loss) not in (ClipPPOLoss, cls) or plan is None:
            raise ValueError(
                "FastClipPPOLoss cannot reproduce this loss's configuration (FastClipPPOLoss.takes is False)"
            )
        loss.__class__ = cls
        loss.__dict__["_fast_plan"] = plan

    @staticmethod
    def _plan(loss: ClipPPOLoss) -> Optional[dict]:
        """What forward calls: the actor's and critic's leaves, the distribution and its parameters' keys; None if
        some part of the configuration is one forward does not reproduce."""
        own_buffers = set(dict(loss.named_buffers(recurse=False)))
        asymmetric = "clip_epsilon" not in own_buffers
        if not options_taken(loss) or (asymmetric and not {"clip_epsilon_low", "clip_epsilon_high"} <= own_buffers):
            return None
        actor = loss.actor_network
        if (
            not isinstance(actor, ProbabilisticTensorDictSequential)
            or actor.return_composite
            or type(actor).get_dist is not ProbabilisticTensorDictSequential.get_dist
            or type(actor).get_dist_params is not ProbabilisticTensorDictSequential.get_dist_params
        ):
            return None
        dist_module = actor.module[-1]
        probabilistic = [m for m in actor.modules() if isinstance(m, ProbabilisticTensorDictModule)]
        if (
            not isinstance(dist_module, ProbabilisticTensorDictModule)
            or probabilistic[-1] is not dist_module
            or type(dist_module).get_dist is not ProbabilisticTensorDictModule.get_dist
        ):
            return None
        dist, bounds = distribution_of(dist_module)
        has_critic = loss.critic_network is not None and loss.critic_coeff is not None and bool(loss.critic_coeff > 0)
        actor_leaves = leaves_of(actor.det_part)
        critic_leaves = leaves_of(loss.critic_network) if has_critic else []
        if dist is None or actor_leaves is None or critic_leaves is None:
            return None
        param_keys = tuple(dist_module.in_keys)
        if not set(param_keys) <= {key for leaf in actor_leaves for key in leaf.out_keys}:
            return None
        if has_critic and loss.tensor_keys.value not in {key for leaf in critic_leaves for key in leaf.out_keys}:
            return None
        plan = {
            "actor": actor_leaves,
            "critic": critic_leaves,
            "has_critic": has_critic,
            "dist": dist,
            "params": param_keys,
            "asymmetric": asymmetric,
            "affine": None,
        }
        if bounds is not None:
            low, high = bounds
            # stock maps (-1, 1) onto the bounds (an AffineTransform after the tanh) only when they are not [-1, 1]
            if bool((high != 1.0).any() or (low != -1.0).any()):
                half_range = (high - low) / 2
                plan["affine"] = ((high + low) / 2, half_range, half_range.abs().log())
        return plan

    def minibatch_keys(self) -> list:
        """The entries of a minibatch that forward reads: the actor's and critic's inputs, the action, its
        log-prob, the advantage and value target, and those that send a minibatch to the stock forward (loss
        masks). A batch `select`ed to these (strict=False) before it is indexed into minibatches gives the
        same losses and gradients while indexing fewer tensors."""
        plan, keys = self._fast_plan, self.tensor_keys
        needed, written = [], set()
        for leaf in (*plan["actor"], *plan["critic"]):
            needed += [key for key in leaf.in_keys if key not in written and key not in needed]
            written.update(leaf.out_keys)
        needed += [keys.action, keys.sample_log_prob, keys.advantage, keys.value_target, *self._watched_keys()]
        return list(dict.fromkeys(needed))

    def _clip_log_bounds(self):
        """log(1 - eps_low), log(1 + eps_high): ClipPPOLoss's bounds on the log-ratio, from its schedulable buffers."""
        if self._fast_plan["asymmetric"]:
            return (-self.clip_epsilon_low).log1p(), self.clip_epsilon_high.log1p()
        return (-self.clip_epsilon).log1p(), self.clip_epsilon.log1p()

    def _watched_keys(self) -> tuple:
        """The entries whose presence changes stock's reduction (loss-mask keys) or normalisation ("shifted_valid")."""
        mask_key = self.loss_mask_key
        if mask_key == "auto":
            return AUTO_LOSS_MASK_KEYS  # "shifted_valid" among them
        return ("shifted_valid",) if mask_key is None else (mask_key, "shifted_valid")

    def _stock_only(self, tensordict: TensorDictBase, advantage, action, prev_log_prob) -> bool:
        """Whether this minibatch needs the stock forward: no advantage yet (stock runs its value estimator),
        a loss mask or "shifted_valid" entry (masked reduction and normalisation), or shapes other than one
        advantage, log-prob and action per element."""
        if advantage is None or action is None or prev_log_prob is None:
            return True
        if any(tensordict.get(key, None) is not None for key in self._watched_keys()):
            return True
        if not all(isinstance(t, torch.Tensor) for t in (advantage, action, prev_log_prob)):
            return True
        batch = tensordict.shape
        action_batch = action.shape if self._fast_plan["dist"] == "categorical" else action.shape[:-1]
        return (
            advantage.shape != (*batch, 1)
            or prev_log_prob.shape != batch
            or action_batch != batch
            or prev_log_prob.requires_grad
            or action.requires_grad
        )

    def forward(self, tensordict: TensorDictBase = None, *args, **kwargs) -> TensorDictBase:
        if not isinstance(tensordict, TensorDictBase) or args or kwargs:  # dispatch's keyword form: stock
            return ClipPPOLoss.forward(self, *(() if tensordict is None else (tensordict,)), *args, **kwargs)
        plan, keys = self._fast_plan, self.tensor_keys
        advantage = tensordict.get(keys.advantage, None)
        action = tensordict.get(keys.action, None)
        prev_log_prob = tensordict.get(keys.sample_log_prob, None)
        if self._stock_only(tensordict, advantage, action, prev_log_prob):
            return ClipPPOLoss.forward(self, tensordict)
        if self.normalize_advantage and advantage.numel() > 1:
            advantage = standardize(advantage)

        written = run_leaves(plan["actor"], tensordict, {})
        params = [written[key] for key in plan["params"]]
        if plan["dist"] == "categorical":
            log_probs = params[0] - params[0].logsumexp(dim=-1, keepdim=True)  # Categorical's normalised logits
            log_prob = log_probs.gather(-1, action.long().unsqueeze(-1)).squeeze(-1)
        else:
            loc, scale = params
            affine = plan["affine"]
            if affine is not None and affine[0].device != loc.device:  # the loss was moved: TanhNormal moves its bounds
                affine = plan["affine"] = tuple(t.to(loc.device) for t in affine)
            # the stock inverse: from the bounds back to (-1, 1), clamped inside it, atanh (the action has no gradient)
            squashed = action if affine is None else (action - affine[0]) / affine[1]
            lim = 1.0 - torch.finfo(squashed.dtype).resolution
            pre = squashed.clamp(-lim, lim).atanh()
            log_jacobian = tanh_log_jacobian(pre)
            if affine is not None:
                log_jacobian = log_jacobian + affine[2].expand(pre.shape)
            log_prob = -log_jacobian.sum(-1) + normal_log_prob(pre, loc, scale).sum(-1)

        log_weight = (log_prob - prev_log_prob).unsqueeze(-1)
        weight = log_weight.exp()
        gain1 = weight * advantage
        log_weight_clip = log_weight.clamp(*self._clip_log_bounds())
        gain2 = log_weight_clip.exp() * advantage
        gain = torch.stack([gain1, gain2], -1).min(dim=-1).values  # stock's min: the same gradient on ties
        out = {"loss_objective": (-gain).mean()}
        if self.diagnostics:
            with torch.no_grad():
                out["clip_fraction"] = (log_weight_clip != log_weight).to(log_weight.dtype).mean()
                out["kl_approx"] = (prev_log_prob - log_prob).unsqueeze(-1).mean()

        if self.entropy_bonus:
            if plan["dist"] == "categorical":
                # Categorical.entropy: normalised logits clamped at the dtype's min, times softmax
                probs = torch.softmax(log_probs, dim=-1)
                entropy = -(log_probs.clamp(min=torch.finfo(log_probs.dtype).min) * probs).sum(-1)
            else:
                # no closed form: stock's Monte Carlo estimate over rsample_and_log_prob's draws of the base
                # Normal (one normal_() call over [samples, *batch, action]), the log-Jacobian at each draw
                shape = (self.samples_mc_entropy, *loc.shape)
                pre = loc + torch.empty(shape, dtype=loc.dtype, device=loc.device).normal_() * scale
                # the Normal's term before the log-Jacobian, as stock: autograd then sums the gradients in its order
                normal = normal_log_prob(pre, loc, scale).sum(-1)
                log_jacobian = tanh_log_jacobian(pre)
                if affine is not None:
                    log_jacobian = log_jacobian + affine[2].expand(pre.shape)
                entropy = -(normal - log_jacobian.sum(-1)).mean(0)
            entropy = entropy.unsqueeze(-1)
            out["entropy"] = entropy.detach().mean()
            out["loss_entropy"] = (-self.entropy_coeff * entropy).mean()

        if plan["has_critic"]:
            state_value = run_leaves(plan["critic"], tensordict, written)[keys.value]
            target_return = tensordict.get(keys.value_target)
            loss_value = distance_loss(target_return, state_value, loss_function=self.loss_critic_type)
            out["loss_critic"] = (self.critic_coeff * loss_value).mean()
            if self.log_explained_variance:
                with torch.no_grad():
                    target, predicted = target_return.detach(), state_value.detach()
                    residual = torch.var(target - predicted, correction=0, dim=0)
                    total = torch.var(target, correction=0, dim=0)
                    out["explained_variance"] = 1.0 - residual / (total + torch.finfo(target.dtype).eps)

        if self.diagnostics:
            with torch.no_grad():
                lw = log_weight.squeeze(-1)
                out["ESS"] = (2 * lw.logsumexp(0) - (2 * lw).logsumexp(0)).exp() / log_weight.shape[0]
                ratio = weight.detach()  # stock recomputes log_weight.exp(): the same values
                out["max_ratio"], out["mean_ratio"] = ratio.max(), ratio.mean()
        return TensorDict(out, batch_size=[])
