"""What every algorithm declares and the few hooks the experiment calls.

An algorithm is one file: a config dataclass (its Hydra schema), capability flags, and
  - `collect_policy`: the TensorDict module that acts while training (with exploration);
  - `frames_per_batch(num_envs)` and `init_random_frames`: what the collector is asked for;
  - `start()`: work done once before the first batch is collected (IL's supervised stage);
  - `update(batch, replay_buffer)`: learn from one collected batch [num_envs, T];
  - `state_dict()` / `load_state_dict()`: everything a checkpoint needs to continue;
  - `replay_buffers()`: the replay buffers it keeps itself (default none), which checkpoints save too.
Evaluation runs `collect_policy` under `ExplorationType.DETERMINISTIC` with dropout off.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, Optional

import torch
from omegaconf import MISSING
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import Categorical, OneHot, TensorSpec
from torchrl.data.replay_buffers import ReplayBuffer
from torchrl.objectives import LossModule, SoftUpdate

from unified.config import at_least, positive, unit_interval
from unified.registry import Registry

ALGORITHMS: Registry[type] = Registry("algo")


@dataclass
class AlgoConfig:
    name: str = MISSING  # the algorithm (a key of ALGORITHMS)
    lr: float = positive(3e-4)  # Adam learning rate
    gamma: float = unit_interval(0.99)  # reward discount
    steps_per_batch: int = positive(32)  # env steps per env in one collected batch (batch = num_envs x this)
    max_grad_norm: float = at_least(0, 10.0)  # gradient-norm clip; 0 disables


def is_discrete(action_spec: TensorSpec) -> bool:
    return isinstance(action_spec, (Categorical, OneHot))


def describe_action_spec(action_spec: TensorSpec) -> str:
    """The action space in a few characters (its spec class and shape), as run metadata records it."""
    return repr(action_spec.__class__.__name__) + str(list(action_spec.shape))


def num_actions(action_spec: TensorSpec) -> int:
    """Discrete: the number of actions; continuous: the action vector's length."""
    if is_discrete(action_spec):
        return int(action_spec.space.n)
    return int(action_spec.shape[-1])


class Algorithm(ABC):
    config_class: ClassVar[type]
    networks: ClassVar[tuple[str, ...]] = ("mlp", "cnn", "lstm")  # network kinds it can use
    needs_demonstrations: ClassVar[bool] = False
    # IL algorithms set this to their loaded dataset (unified.datasets.Demonstrations); the
    # experiment then checks it fits the env and logs returns against the demonstrator's
    demonstrations = None

    @property
    def reference_return(self) -> Optional[float]:
        """The demonstrations' mean episode return (None without demonstrations)."""
        return None if self.demonstrations is None else self.demonstrations.average_episode_reward

    @staticmethod
    @abstractmethod
    def on_policy() -> bool:
        """True: learns from the batch just collected; False: from a replay buffer."""

    @staticmethod
    def supports_discrete() -> bool:
        return True

    @staticmethod
    def supports_continuous() -> bool:
        return True

    def __init__(self, cfg, network_cfg, observation_shape, action_spec: TensorSpec, device: torch.device):
        self.cfg, self.network_cfg, self.device = cfg, network_cfg, device
        self.observation_shape = tuple(observation_shape)
        self.action_spec = action_spec
        self.collect_policy: TensorDictModuleBase

    def frames_per_batch(self, num_envs: int) -> int:
        return num_envs * self.cfg.steps_per_batch

    @property
    def init_random_frames(self) -> int:
        """Frames of uniformly random actions before the policy acts (off-policy: `learning_starts`)."""
        return 0 if self.on_policy() else self.cfg.learning_starts

    def start(self) -> dict[str, float]:
        """Learning that comes before any interaction: the experiment calls it once before the
        first batch is collected, on the training clock (GAIL's BC warm start, DAgger's expert
        network), so the first window is the trained policy's, not an untrained one's. Returns
        scalars to log with the first batch; {} when there is nothing (left) to do, as after a resume."""
        return {}

    @abstractmethod
    def update(self, batch: TensorDictBase, replay_buffer: Optional[ReplayBuffer]) -> dict[str, float]:
        """Learns from one collected batch [num_envs, T]; returns scalars to log (losses, ...)."""

    def replay_buffer_size(self) -> int:
        """Transitions kept by the experiment's replay buffer (off-policy: `buffer_size`; 0: none)."""
        return 0 if self.on_policy() else self.cfg.buffer_size

    def replay_buffers(self) -> dict[str, ReplayBuffer]:
        """Replay buffers the algorithm keeps itself (A2C's replay variant), by name: checkpoints save
        and restore them exactly, beside the experiment's buffer. {} for none (the default)."""
        return {}

    @abstractmethod
    def modules(self) -> dict[str, torch.nn.Module]:
        """Named modules whose parameters a checkpoint stores."""

    @abstractmethod
    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """Named optimizers whose state a checkpoint stores."""

    def extra_state(self) -> dict:
        """Counters and schedules beyond modules and optimizers (plain Python values / tensors)."""
        return {}

    def load_extra_state(self, state: dict) -> None:
        pass

    def state_dict(self) -> dict:
        return {
            "modules": {k: m.state_dict() for k, m in self.modules().items()},
            "optimizers": {k: o.state_dict() for k, o in self.optimizers().items()},
            "extra": self.extra_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        for k, m in self.modules().items():
            m.load_state_dict(state["modules"][k])
        for k, o in self.optimizers().items():
            o.load_state_dict(state["optimizers"][k])
        self.load_extra_state(state.get("extra", {}))


class ForeachSoftUpdate(SoftUpdate):
    """TorchRL's SoftUpdate (target <- (1 - tau) target + tau online, the same lerp), applied to all
    parameter pairs in one fused `torch._foreach_lerp_`. TorchRL's step walks the pairs one by one
    through TensorDict lookups: 0.38 ms per call for DDPG's two small MLPs, a tenth of a DDPG update."""

    def __init__(self, loss_module: LossModule, *, tau: float):
        super().__init__(loss_module, tau=tau)
        keys = list(self._sources.keys(True, True))  # the distinct pairs init_ kept
        self._source_data = [self._sources.get(key).data for key in keys]
        self._target_data = [self._targets.get(("target_" + key[0], *key[1:]) if isinstance(key, tuple) else "target_" + key).data
                             for key in keys]

    @torch.no_grad()
    def step(self) -> None:
        torch._foreach_lerp_(self._target_data, self._source_data, 1 - self.eps)


def mean_logs(logs: list[dict[str, float]]) -> dict[str, float]:
    """The mean of each scalar over several gradient steps' logs (the same keys in each)."""
    return {k: sum(log[k] for log in logs) / len(logs) for k in logs[0]}


def make_adam(params, lr: float) -> torch.optim.Adam:
    """Adam with the fused kernel: measured ~1.6x faster per step than the default for our
    small networks on CPU (the per-step cost is overhead, not arithmetic)."""
    return torch.optim.Adam(params, lr=lr, fused=True)


def clip_and_step(loss: torch.Tensor, params, optimizer: torch.optim.Optimizer, max_grad_norm: float) -> float:
    """One gradient step; returns the gradient norm before clipping (0 when clipping is off)."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    norm = torch.nn.utils.clip_grad_norm_(params, max_grad_norm) if max_grad_norm > 0 else torch.zeros(())
    optimizer.step()
    return float(norm)


def support_table(registry: Registry = ALGORITHMS) -> str:
    """The thesis's Table 3 (algorithm x action type x observation type) as Markdown, from each
    registered algorithm's own declarations (docs/algorithms.md is this, written by
    scripts/algorithms_table.py and checked against the code by tests/test_algorithms_table.py)."""

    def mark(flag: bool) -> str:
        return "yes" if flag else "-"

    lines = ["| algorithm | discrete actions | continuous actions | vector obs (mlp) | pixels (cnn) | recurrent (lstm) | learns from |",
             "|---|---|---|---|---|---|---|"]
    for entry in sorted(registry.entries(), key=lambda e: e.name):
        cls = entry.target
        source = "demonstrations" if cls.needs_demonstrations else ("its own batches (on-policy)" if cls.on_policy() else "a replay buffer (off-policy)")
        lines.append(f"| `{entry.name}` | {mark(cls.supports_discrete())} | {mark(cls.supports_continuous())} | {mark('mlp' in cls.networks)} "
                     f"| {mark('cnn' in cls.networks)} | {mark('lstm' in cls.networks)} | {source} |")
    return "\n".join(lines) + "\n"
