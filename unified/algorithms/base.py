"""What every algorithm declares and the few hooks the experiment calls.

An algorithm is one file: a config dataclass (its Hydra schema), capability flags (the action
types it supports, `accepts_recurrent` / `accepts_image_input` for the networks' capabilities:
`accepted_networks`, `check_supported`), and
  - `collect_policy`: the TensorDict module that acts while training (with exploration);
  - `frames_per_batch(num_envs)` and `init_random_frames`: what the collector is asked for;
  - `start()`: work done once before the first batch is collected (IL's supervised stage);
  - `replay_buffer_size()` / `make_replay_buffer(device)`: the replay buffer the experiment keeps
    for it (none when the size is 0) and passes to `update`;
  - `update(batch, replay_buffer)`: learn from one collected batch [num_envs, T];
  - `state_dict()` / `load_state_dict()`: everything a checkpoint needs to continue;
  - `replay_buffers()`: replay buffers it keeps itself (default none), which checkpoints save too.
An algorithm builds TorchRL's stock modules only; the experiment may swap hand-written equivalents in after the
build (docs/performance.md).
Evaluation runs `collect_policy` under `ExplorationType.DETERMINISTIC` with dropout off.
Also here: helpers several algorithms share (Adam, gradient steps, recurrent critics' values).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, Optional

import torch
from omegaconf import MISSING
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer, TensorSpec
from torchrl.data.replay_buffers import ReplayBuffer
from torchrl.modules import set_recurrent_mode

from unified.common.errors import UserError
from unified.common.registry import Registry
from unified.common.specs import is_discrete
from unified.config.settings import at_least, positive, unit_interval
from unified.envs.normalization import RAW_OBSERVATION
from unified.networks import NETWORKS
from unified.networks.base import is_dict_shape, is_image_shape, is_recurrent

ALGORITHMS: Registry[type] = Registry("algo")


@dataclass
class AlgoConfig:
    name: str = MISSING  # the algorithm (a key of ALGORITHMS)
    lr: float = positive(3e-4)  # Adam learning rate
    gamma: float = unit_interval(0.99)  # reward discount
    steps_per_batch: int = positive(32)  # env steps per env in one collected batch (batch = num_envs x this)
    max_grad_norm: float = at_least(0, 10.0)  # gradient-norm clip; 0 disables


class Algorithm(ABC):
    accepts_recurrent: ClassVar[bool] = True  # can learn with a recurrent network (Network.recurrent)
    accepts_image_input: ClassVar[bool] = True  # can use a network that needs images (Network.image_input)
    needs_demonstrations: ClassVar[bool] = False
    # collector.workers > 1 sends the collection policy's weights and buffers to the workers: an algorithm whose
    # collection changes in other ways (a plain attribute, as DAgger's beta) sets this False and is refused there
    collects_in_workers: ClassVar[bool] = True
    # IL algorithms set this to their loaded dataset (unified.datasets.Demonstrations); the
    # experiment then checks it fits the env and logs returns against the demonstrator's
    demonstrations = None

    @property
    def reference_return(self) -> Optional[float]:
        """The demonstrations' mean episode return (None without demonstrations)."""
        return None if self.demonstrations is None else self.demonstrations.average_episode_reward

    @staticmethod
    def on_policy() -> bool:
        """True (the default): learns from the batch just collected; off-policy algorithms return False
        (then `learning_starts` random frames come first, and `buffer_size` sizes the experiment's buffer)."""
        return True

    @staticmethod
    def supports_discrete() -> bool:
        return True

    @staticmethod
    def supports_continuous() -> bool:
        return True

    def __init__(self, cfg, network_cfg, observation_shape, action_spec: TensorSpec, device: torch.device):
        self.cfg, self.network_cfg, self.device = cfg, network_cfg, device
        self.recurrent = is_recurrent(network_cfg)  # the network keeps a state: learning runs on sequences
        # a tuple, or {key: shape} for dict observations (unified.envs.base.observation_shape)
        self.observation_shape = observation_shape if is_dict_shape(observation_shape) else tuple(observation_shape)
        self.action_spec = action_spec
        self.collect_policy: TensorDictModuleBase
        self.frames_seen = 0  # frames the replay learners' `store_batch` counted (REINFORCE counts its own)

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

    def make_replay_buffer(
        self, device: torch.device, frame_stack: int = 1, goal_reward=None
    ) -> TensorDictReplayBuffer:
        """The replay buffer the experiment keeps (when `replay_buffer_size()` > 0) and passes to
        `update`: TorchRL's, on `device`, sampling `algo.batch_size` transitions by default. Image observations
        stacked `frame_stack` > 1 deep (CatFrames) get one that stores each frame once; `algo.her=true` one that
        relabels goals with the goal env's `goal_reward` (unified/algorithms/her.py)."""
        if getattr(self.cfg, "her", False):
            from unified.algorithms.her import her_replay_buffer

            return her_replay_buffer(
                self.replay_buffer_size(),
                self.cfg.batch_size,
                device,
                goal_reward,
                self.cfg.her_k,
                self.cfg.her_strategy,
            )
        image = is_image_shape(self.observation_shape)
        return replay_buffer_for(
            self.replay_buffer_size(), getattr(self.cfg, "batch_size", 1), device, frame_stack if image else 1
        )

    def store_batch(self, batch: TensorDictBase, replay_buffer: ReplayBuffer, keys: Optional[tuple] = None) -> bool:
        """The replay learners' first step in `update`: the batch's transitions (only `keys`, if given)
        into the replay buffer, counted in `frames_seen`; True once `learning_starts` frames were seen."""
        # env.normalize_obs keeps the env's own observation beside the normalised one: learners never read it
        rows = batch.exclude(RAW_OBSERVATION, ("next", RAW_OBSERVATION)) if keys is None else batch.select(*keys)
        steps = self.frames_per_batch(rows.shape[0]) // rows.shape[0]
        if rows.ndim == 2 and rows.shape[1] > steps and rows.shape[1] % steps == 0:
            # several batches' worth in one (a random phase collected in large batches): stored in the order those
            # batches would be
            rows = rows.reshape(rows.shape[0], -1, steps).transpose(0, 1)
        # a frame-stack buffer takes the [.., num_envs, T] layout: it links each env's frames to its previous step's
        replay_buffer.extend(rows if getattr(replay_buffer, "takes_streams", False) else rows.reshape(-1))
        self.frames_seen += batch.numel()
        return self.frames_seen >= self.cfg.learning_starts

    def replay_buffers(self) -> dict[str, ReplayBuffer]:
        """Replay buffers the algorithm keeps itself, by name: checkpoints save and restore them
        exactly, beside the experiment's buffer. {} for none (the default, and every algorithm here)."""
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


def replay_buffer_for(capacity: int, batch_size: int, device, frame_stack: int = 1) -> TensorDictReplayBuffer:
    """A buffer of `capacity` transitions on `device`: TorchRL's LazyTensorStorage, or for image observations
    stacked `frame_stack` > 1 deep, a FrameStackStorage (unified/algorithms/frame_storage.py) that keeps each
    frame once and samples exactly what the LazyTensorStorage would."""
    if frame_stack > 1:
        from unified.algorithms.frame_storage import frame_stack_buffer

        return frame_stack_buffer(capacity, frame_stack, batch_size, device)
    return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity, device=device), batch_size=batch_size)


def mean_logs(logs: list[dict[str, float]]) -> dict[str, float]:
    """The mean of each scalar over several gradient steps' logs (the same keys in each)."""
    return {k: sum(log[k] for log in logs) / len(logs) for k in logs[0]}


def make_adam(params, lr: float) -> torch.optim.Adam:
    """Adam with the fused kernel: one kernel per step for all parameters, where the per-step cost
    of our small networks on CPU is overhead, not arithmetic (the same algorithm as the default)."""
    return torch.optim.Adam(params, lr=lr, fused=True)


def clip_and_step(loss: torch.Tensor, params, optimizer: torch.optim.Optimizer, max_grad_norm: float) -> float:
    """One gradient step; returns the gradient norm before clipping (0 when clipping is off)."""
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    norm = torch.nn.utils.clip_grad_norm_(params, max_grad_norm) if max_grad_norm > 0 else torch.zeros(())
    optimizer.step()
    return float(norm)


def sequence_values(critic: TensorDictModuleBase, batch: TensorDictBase) -> None:
    """V(s_t) and V(s_t+1) of a recurrent critic, run over each env's sequence of `batch` [num_envs, T],
    written as "state_value" and ("next", "state_value") (GAE's vmap over both cannot run an LSTM)."""
    keys = [*critic.in_keys, "is_init"]
    root = batch.select(*keys, strict=False)
    nxt = batch.get("next").select(*keys, strict=False)
    # a sequence restarts where the env was reset, in the "next" view too
    nxt.set("is_init", nxt.get("is_init") | root.get("is_init"))
    with set_recurrent_mode(True):
        batch.set("state_value", critic(root).get("state_value"))
        batch.set(("next", "state_value"), critic(nxt).get("state_value"))


# ---------------------------------------------------------------------------- capabilities
def _network_order(entry) -> tuple:
    """Plain networks first, then image encoders, then recurrent ones (then by name)."""
    return entry.target.recurrent, entry.target.image_input, entry.name


def accepts(algo_cls: type[Algorithm], network_cls: type) -> bool:
    """Whether the algorithm accepts every capability the network kind has."""
    return (algo_cls.accepts_recurrent or not network_cls.recurrent) and (
        algo_cls.accepts_image_input or not network_cls.image_input
    )


def concrete_networks() -> list:
    """The registered network kinds that build themselves (not network=auto, which picks one of them),
    plain ones first, then image encoders, then recurrent ones."""
    return [entry for entry in sorted(NETWORKS.entries(), key=_network_order) if not entry.target.chooses]


def accepted_networks(algo_cls: type[Algorithm], obs_shape=None) -> list[str]:
    """The registered network kinds the algorithm can use (plain, image, recurrent ones in that order);
    with `obs_shape`, only those that can take such observations."""
    return [
        entry.name
        for entry in concrete_networks()
        if accepts(algo_cls, entry.target) and (obs_shape is None or entry.target.takes(obs_shape))
    ]


def check_supported(
    algo_cls: type[Algorithm],
    algo_name: str,
    network_name: str,
    env_name: str,
    action_spec,
    observation_shape=None,
    requested: Optional[str] = None,
) -> None:
    """An algorithm or network asked to act where it cannot is a user mistake: one line saying what it
    takes. `network_name`: the network that will be built; `requested`: the one asked for, when it chose
    that one (network=auto); `observation_shape`: one env's, checked against what the network takes."""
    from unified.networks.base import describe_observations

    if is_discrete(action_spec) and not algo_cls.supports_discrete():
        raise UserError(
            f"algo={algo_name} needs continuous actions, env={env_name} has discrete ones; pick another algo or env"
        )
    if not is_discrete(action_spec) and not algo_cls.supports_continuous():
        raise UserError(
            f"algo={algo_name} needs discrete actions, env={env_name} has continuous ones; "
            "pick an algo such as ppo, or another env"
        )
    network = NETWORKS[network_name].target
    fitting = accepted_networks(algo_cls, observation_shape)
    if observation_shape is not None and not network.takes(observation_shape):
        obs = describe_observations(observation_shape)
        if not fitting:
            raise UserError(
                f"network={network_name} cannot take env={env_name}'s {obs}, nor can any network algo={algo_name} "
                f"works with (network={'|'.join(accepted_networks(algo_cls))}); pick another algo or env"
            )
        auto = [
            e.name
            for e in NETWORKS.entries()
            if e.target.chooses
            and e.target.choose(observation_shape if is_dict_shape(observation_shape) else tuple(observation_shape))
            in fitting
        ]
        raise UserError(
            f"network={network_name} cannot take env={env_name}'s {obs}; use "
            + " or ".join(f"network={name}" for name in ["|".join(fitting), *auto])
        )
    if not accepts(algo_cls, network):
        chose = (
            f"network={requested} picked network={network_name} for env={env_name}, and "
            if requested and requested != network_name
            else ""
        )
        if observation_shape is not None and not fitting:
            raise UserError(
                f"{chose}algo={algo_name} works only with network={'|'.join(accepted_networks(algo_cls))}, which "
                f"cannot take env={env_name}'s {describe_observations(observation_shape)}; pick another algo or env"
            )
        raise UserError(
            f"{chose}algo={algo_name} does not work with network={network_name}; "
            f"use network={'|'.join(fitting or accepted_networks(algo_cls))}"
        )


def support_table(registry: Registry = ALGORITHMS) -> str:
    """The thesis's Table 3 (algorithm x action type x network) as Markdown, from each registered
    algorithm's own declarations and each registered network's capabilities (docs/algorithms.md is
    this, written by scripts/algorithms_table.py and checked against the code by
    tests/algorithms/test_algorithms_table.py)."""

    def mark(flag: bool) -> str:
        return "yes" if flag else "-"

    def label(entry) -> str:
        target = entry.target
        kind = (
            "recurrent"
            if target.recurrent
            else "pixels"
            if target.image_input
            else "dict obs"
            if target.takes_dicts
            else "vector obs"
        )
        return f"{kind} ({entry.name})"

    networks = concrete_networks()  # network=auto is one of these, picked per env
    lines = [
        "| algorithm | discrete actions | continuous actions | "
        + " | ".join(label(n) for n in networks)
        + " | learns from |",
        "|---|---|---|" + "---|" * len(networks) + "---|",
    ]
    for entry in sorted(registry.entries(), key=lambda e: e.name):
        cls = entry.target
        source = (
            "demonstrations"
            if cls.needs_demonstrations
            else ("its own batches (on-policy)" if cls.on_policy() else "a replay buffer (off-policy)")
        )
        marks = " | ".join(mark(accepts(cls, n.target)) for n in networks)
        lines.append(
            f"| `{entry.name}` | {mark(cls.supports_discrete())} | {mark(cls.supports_continuous())} "
            f"| {marks} | {source} |"
        )
    return "\n".join(lines) + "\n"
