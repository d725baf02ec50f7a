"""REINFORCE: the likelihood-ratio policy gradient with Monte Carlo returns.

Williams, "Simple statistical gradient-following algorithms for connectionist reinforcement
learning", 1992. TorchRL pieces: `ReinforceLoss` (-log pi(a|s) * advantage, plus the baseline's
value loss), `reward2go` (the discounted return-to-go, restarting at every episode end), and
unified.networks.heads's `make_actor` (Categorical / TanhNormal policy). Thesis Algorithm 2 (section 3.3);
`network=lstm` is its REINFORCE+LSTM.

Why a carry: a Monte Carlo return G_t needs every reward up to the end of t's episode, but a
collected batch [num_envs, T] cuts episodes at both ends. Each update therefore appends the
new batch to the steps still waiting from earlier batches (per env, along time), learns from
every step whose episode has ended by now (its G_t is exact, never a truncated sum), exactly
once, and carries the rest over. No step is bootstrapped or cut short, so the gradient is the
plain REINFORCE one; a step of an episode spanning several batches is learned one or more
updates after it was collected (slightly off-policy, like any batched REINFORCE). The carry is
not checkpointed: a resumed run starts its envs afresh, so the open episodes end there anyway.
With an LSTM each update runs the policy over the time span holding the steps it learns, from the
recurrent state the collector stored at the span's first step (`algo.bptt_steps` cuts it into
shorter chunks, each from its own stored state), not over the whole carry again.

`baseline=true` subtracts a learned V(s) (trained towards G_t) from G_t: same expected gradient,
lower variance (Williams 1992); `baseline=false` is the thesis's plain form (b(s) = 0). The
baseline has its own Adam and gradient clip: its squared errors grow with the returns, and in a
joint clip they would shrink the policy's step until learning stalls.
`shared_network=true` trades that for speed: the baseline becomes a head on the policy's own
trunk (one network to run and train instead of two), with one Adam and one clip for both losses.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.modules import TanhNormal, set_recurrent_mode
from torchrl.objectives import ReinforceLoss
from torchrl.objectives.value.functional import reward2go

from unified.algorithms.base import ALGORITHMS, AlgoConfig, Algorithm, clip_and_step, make_adam, mean_logs
from unified.common.errors import UserError
from unified.config.settings import at_least, positive
from unified.loop.state import tensordict_from_items, tensordict_items
from unified.networks import build_network
from unified.networks.base import input_keys, is_dict_shape
from unified.networks.heads import make_actor, make_shared_actor_critic

NAN = float("nan")


@dataclass
class ReinforceConfig(AlgoConfig):
    name: str = "reinforce"
    lr: float = positive(1e-3)
    steps_per_batch: int = positive(64)  # env steps per env between updates; open episodes wait for the next ones
    baseline: bool = True  # subtract a learned V(s) from the return; false: the thesis's plain REINFORCE
    normalize_advantage: bool = True  # standardize the advantages over each update's steps
    max_carry: int = positive(
        4096
    )  # steps per env kept while their episode is open; older ones are dropped (no time limit)
    # 0: learn a step only once its episode has ended (the exact Monte Carlo return). H > 0: also once
    # H later steps of its still-open episode are known, at the first update that has them, from the
    # return summed over the later steps known then (H to H + steps_per_batch - 1 of them; the rewards
    # past them are left out: an error of at most gamma^H of the tail; 0.99^460 < 1%). For
    # long episodes (Catch's last ~1500 steps): an update every batch instead of one per episode end.
    return_horizon: int = at_least(0, 0)
    # learn only once at least this many steps (all envs together) are learnable; fewer wait for later batches.
    # With return_horizon 0 episodes end at scattered times: an update of a few dozen steps is still a full Adam step
    min_learn_steps: int = at_least(0, 0)
    # gradient steps per update, each on its own share of the steps (one pass: each step is still
    # learned once, from advantages computed before the first); feed-forward networks only
    minibatches: int = positive(1)
    max_grad_norm: float = at_least(0, 1.0)
    # weight of the policy's mean entropy, added to the objective (not in ReinforceLoss, so here):
    # keeps the policy from turning deterministic before it has found the reward (Williams and Peng 1991)
    entropy_coeff: float = at_least(0, 0.0)
    # entropy_anneal_frames > 0: after entropy_anneal_start frames the weight falls linearly from
    # entropy_coeff to entropy_coeff_final over this many frames, then stays there: exploration early,
    # a sharp policy late (a perfect Catch window needs every stream to catch every ball)
    entropy_coeff_final: float = at_least(0, 0.0)
    entropy_anneal_start: int = at_least(0, 0)
    entropy_anneal_frames: int = at_least(0, 0)
    # network=lstm: backpropagate through at most this many steps (0: the whole span learned at once);
    # each chunk starts from the recurrent state the collector stored at its first step
    bptt_steps: int = at_least(0, 0)
    # with baseline=true: the baseline is a linear head on the policy's network up to its last hidden
    # layer (or an LSTM's output), so one network is run and trained, not two; policy and value
    # then share one optimizer and one gradient clip, the value loss weighted by critic_coeff
    shared_network: bool = False
    critic_coeff: float = at_least(0, 0.5)


def monte_carlo_returns(reward: torch.Tensor, done: torch.Tensor, gamma: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Discounted return-to-go along dim -2 of [envs, T, 1] and where it is exact.

    `reward2go` restarts the sum after every done; after a row's last done the episode is still
    open and its sum is cut short: `complete` ([envs, T], bool) is False there.
    """
    returns = reward2go(reward, done, gamma, time_dim=-2)
    ends_later = done.squeeze(-1).flip(-1).cummax(-1).values.flip(-1)  # a done at this step or after it
    return returns, ends_later


class ZeroValue(nn.Module):
    """b(s) = 0: REINFORCE without a baseline, through the same loss (ReinforceLoss needs a critic)."""

    def __init__(self, obs_dims: int):
        super().__init__()
        self.obs_dims = obs_dims

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return observation.new_zeros(*observation.shape[: observation.ndim - self.obs_dims], 1)


@ALGORITHMS.register("reinforce", config=ReinforceConfig)
class Reinforce(Algorithm):
    def __init__(self, cfg: ReinforceConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        if cfg.minibatches > 1 and self.recurrent:
            raise UserError(
                "algo.minibatches > 1 splits an update's steps, which an LSTM learns as sequences; "
                "use algo.minibatches=1 with network=lstm"
            )
        if cfg.shared_network:
            if not cfg.baseline:
                raise UserError(
                    "algo.shared_network=true shares the policy's network with the learned baseline; "
                    "it needs algo.baseline=true"
                )
            self.actor, self.critic, loss_critic = make_shared_actor_critic(
                network_cfg, observation_shape, action_spec, device
            )
            self.learned = list(self.actor.parameters()) + list(loss_critic.parameters())
        else:
            self.actor = make_actor(network_cfg, observation_shape, action_spec).to(device)
            if cfg.baseline:
                self.critic = build_network(network_cfg, observation_shape, 1, "state_value").to(device)
            else:
                key = input_keys(observation_shape)[0]  # any one key: only its batch dims are read
                shape = observation_shape[key] if is_dict_shape(observation_shape) else observation_shape
                self.critic = TensorDictModule(ZeroValue(len(shape)), in_keys=[key], out_keys=["state_value"])
            loss_critic = self.critic
            self.learned = list(self.actor.parameters())  # the policy's; a baseline has its own optimizer
        self.collect_policy = self.actor
        self.loss = ReinforceLoss(self.actor, loss_critic, loss_critic_type="l2", reduction="none")
        self.actor_optimizer = make_adam(self.learned, cfg.lr)
        separate = cfg.baseline and not cfg.shared_network
        self.critic_optimizer = make_adam(self.critic.parameters(), cfg.lr) if separate else None
        self.carry: Optional[TensorDictBase] = (
            None  # [envs, L] steps of still-open episodes (and learned ones before them)
        )
        self.carry_learned: Optional[torch.Tensor] = None  # [envs, L] which of those were learned already
        self.frames_seen = 0  # for the entropy weight's schedule

    def modules(self):
        return {"actor": self.actor, "critic": self.critic}

    def optimizers(self):
        return {
            "actor": self.actor_optimizer,
            **({"critic": self.critic_optimizer} if self.critic_optimizer is not None else {}),
        }

    def extra_state(self):
        # the open episodes' steps carried to the next update: without them a resumed run learns otherwise
        carry = (
            None
            if self.carry is None
            else {
                "steps": tensordict_items(self.carry),
                "shape": list(self.carry.shape),
                "learned": self.carry_learned.cpu(),
            }
        )
        return {"frames_seen": self.frames_seen, "carry": carry}

    def load_extra_state(self, state):
        self.frames_seen = state.get("frames_seen", 0)
        carry = state.get("carry")
        if carry is None:
            self.carry = self.carry_learned = None
        else:
            self.carry = tensordict_from_items(carry["steps"], carry["shape"], self.device)
            self.carry_learned = carry["learned"].to(self.device)

    def entropy_weight(self) -> float:
        """The entropy bonus's weight now: entropy_coeff, annealed linearly to entropy_coeff_final."""
        cfg = self.cfg
        if cfg.entropy_anneal_frames <= 0:
            return cfg.entropy_coeff
        done = min(1.0, max(0, self.frames_seen - cfg.entropy_anneal_start) / cfg.entropy_anneal_frames)
        return cfg.entropy_coeff + done * (cfg.entropy_coeff_final - cfg.entropy_coeff)

    def update(self, batch: TensorDictBase, replay_buffer=None) -> dict[str, float]:
        cfg = self.cfg
        entropy_weight = self.entropy_weight()  # the weight for this batch, before counting its frames
        self.frames_seen += batch.numel()
        fresh = torch.zeros(batch.shape, dtype=torch.bool, device=batch.device)
        if self.carry is None:
            data, learned = batch, fresh
        else:
            data, learned = torch.cat([self.carry, batch], dim=1), torch.cat([self.carry_learned, fresh], dim=1)
        returns, complete = monte_carlo_returns(data["next", "reward"], data["next", "done"], cfg.gamma)
        if cfg.return_horizon > 0:  # steps with return_horizon known successors: learnable now
            known_after = torch.arange(data.shape[1] - 1, -1, -1, device=complete.device)
            complete = complete | (known_after >= cfg.return_horizon)
        learn = complete & ~learned
        n = int(learn.sum())
        if n < max(1, cfg.min_learn_steps):  # nothing learned now: the learnable steps wait with the open ones
            self._keep_open(data, learned)
            # the same columns as a learning step (updates.csv takes its header from the first row)
            return {
                "loss_actor": NAN,
                "loss_value": NAN,
                "learned_steps": 0.0,
                "grad_norm": NAN,
                **self._entropy_columns(NAN, entropy_weight),
            }
        self._keep_open(data, complete)

        data.set("value_target", returns)
        # an MLP needs only the steps; an LSTM sequences: the time span holding every env's steps to
        # learn (one contiguous run per env; the mask picks them), started from the recurrent state
        # the collector stored at its first step, so the carried steps before it are not re-run
        if self.recurrent:
            span = learn.any(0).nonzero().squeeze(-1)
            first, last = int(span[0]), int(span[-1])
            td, mask = data[:, first : last + 1], learn[:, first : last + 1]
            if cfg.bptt_steps > 0:  # LSTMModule cuts its sequences at is_init and starts each from its stored state
                td = td.clone(False)
                is_init = td["is_init"].clone()
                is_init[:, :: cfg.bptt_steps] = True
                td.set("is_init", is_init)
        else:
            td, mask = data[learn], None
        with torch.no_grad(), set_recurrent_mode(self.recurrent):
            advantage = td["value_target"] - self.critic(td.select(*self.critic.in_keys, strict=False))["state_value"]
        if cfg.normalize_advantage and n > 1:
            chosen = advantage[mask] if mask is not None else advantage
            advantage = (advantage - chosen.mean()) / (chosen.std() + 1e-8)
        td.set("advantage", advantage)
        if cfg.minibatches == 1:
            logs = self._learn(td, mask, entropy_weight)
        else:  # feed-forward: td is [n] steps; a random split, each share one gradient step
            logs = mean_logs(
                [
                    self._learn(td[i], None, entropy_weight)
                    for i in torch.randperm(n, device=td.device).chunk(cfg.minibatches)
                ]
            )
        return {
            "loss_actor": logs.pop("loss_actor"),
            "loss_value": logs.pop("loss_value"),
            "learned_steps": float(n),
            "grad_norm": logs.pop("grad_norm"),
            **logs,
        }  # grad_norm: the policy's (and a shared baseline's)

    def _learn(self, td: TensorDictBase, mask: Optional[torch.Tensor], entropy_weight: float) -> dict[str, float]:
        """One gradient step on the steps of td (those of mask, for sequences) with their advantages."""
        cfg = self.cfg
        with set_recurrent_mode(self.recurrent):
            out = self.loss(td)
        loss_actor, loss_value = _mean(out["loss_actor"], mask), _mean(out["loss_value"], mask)
        logs = {}
        objective = loss_actor
        if self._uses_entropy():  # a second pass through the actor: ReinforceLoss keeps its distribution to itself
            with set_recurrent_mode(self.recurrent):
                entropy = _mean(policy_entropy(self.actor.get_dist(td)), mask)
            objective = loss_actor - entropy_weight * entropy
            logs = self._entropy_columns(float(entropy.detach()), entropy_weight)
        if cfg.shared_network:
            objective = objective + cfg.critic_coeff * loss_value
        grad_norm = clip_and_step(objective, self.learned, self.actor_optimizer, cfg.max_grad_norm)
        if self.critic_optimizer is not None:
            clip_and_step(loss_value, list(self.critic.parameters()), self.critic_optimizer, cfg.max_grad_norm)
        return {
            "loss_actor": float(loss_actor.detach()),
            "loss_value": float(loss_value.detach()),
            "grad_norm": grad_norm,
            **logs,
        }

    def _uses_entropy(self) -> bool:
        return self.cfg.entropy_coeff > 0 or (self.cfg.entropy_anneal_frames > 0 and self.cfg.entropy_coeff_final > 0)

    def _entropy_columns(self, entropy: float, weight: float) -> dict[str, float]:
        """updates.csv's entropy columns (the same ones on every row: the csv's header is the first row's)."""
        if not self._uses_entropy():
            return {}
        return {"entropy": entropy, **({"entropy_coeff": weight} if self.cfg.entropy_anneal_frames > 0 else {})}

    def _keep_open(self, data: TensorDictBase, complete: torch.Tensor) -> None:
        """Carries the steps from the first open one of any env on (all envs share the time dim)."""
        width = data.shape[1]
        open_at = torch.where(complete, width, torch.arange(width, device=complete.device))  # first open step per env
        start = max(int(open_at.min()), width - self.cfg.max_carry)
        if start >= width:
            self.carry = self.carry_learned = None
        else:
            self.carry, self.carry_learned = data[:, start:], complete[:, start:]  # complete steps are learned now


def policy_entropy(dist) -> torch.Tensor:
    """Per-step entropy of make_actor's policy: exact for its Categorical; for its TanhNormal, which
    has no closed form, the one-sample estimate -log pi(a|s), a ~ pi (reparameterised)."""
    if isinstance(dist, TanhNormal):
        return -dist.log_prob(dist.rsample())
    return dist.entropy()


def _mean(x: torch.Tensor, mask: Optional[torch.Tensor]) -> torch.Tensor:
    return x.mean() if mask is None else x[mask].mean()
