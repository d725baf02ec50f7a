"""Deep Q-learning, with or without a target network.

Mnih et al., "Human-level control through deep reinforcement learning", Nature 2015.
TorchRL pieces: `QValueActor`, `DQNLoss` (TD(0) target), `HardUpdate` / `SoftUpdate` for the target network,
`EGreedyModule` for epsilon-greedy exploration, a `TensorDictReplayBuffer` (the experiment's).

`exploration=dropout` is the thesis's "Bayesian" method (section 3.3): always the greedy action,
but from a Q-network whose dropout stays active while acting, so its random errors explore.
"""

from __future__ import annotations

from dataclasses import dataclass

from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.modules import EGreedyModule, QValueActor
from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate, ValueEstimators

from unified.algorithms.base import ALGORITHMS, AlgoConfig, Algorithm, clip_and_step, make_adam
from unified.config.settings import Choice, at_least, positive, unit_interval
from unified.networks import build_network


class Exploration(Choice):
    egreedy = "egreedy"
    dropout = "dropout"


@dataclass
class DQNConfig(AlgoConfig):
    name: str = "dqn"
    lr: float = positive(2.5e-3)
    steps_per_batch: int = positive(8)  # env steps per env between learning phases
    updates_per_batch: int = positive(4)  # gradient steps after each collected batch
    batch_size: int = positive(128)  # transitions per gradient step
    buffer_size: int = positive(100_000)  # replay buffer capacity (transitions)
    learning_starts: int = at_least(0, 1_000)  # frames of uniformly random actions before learning starts
    target_network: bool = True  # False: bootstrap from the online network (thesis's variant)
    target_update_interval: int = positive(50)  # hard update every this many gradient steps (when tau == 0)
    tau: float = unit_interval(0.0)  # > 0: soft (Polyak) target update with this rate after every gradient step
    double_dqn: bool = False  # Double DQN target (needs target_network)
    exploration: Exploration = Exploration.egreedy  # egreedy | dropout (thesis "Bayesian")
    eps_start: float = unit_interval(1.0)  # epsilon-greedy: initial random-action probability
    eps_end: float = unit_interval(0.02)  # epsilon-greedy: final probability
    eps_frames: int = at_least(0, 10_000)  # epsilon-greedy: frames over which epsilon decays linearly
    dropout: float = unit_interval(0.1, high_open=True)  # dropout exploration: drop probability in the hidden layers
    loss_function: str = "l2"  # l2 | smooth_l1


@ALGORITHMS.register("dqn", config=DQNConfig)
class DQN(Algorithm):
    accepts_recurrent = False  # sequence replay for LSTM Q-learning is not built

    @staticmethod
    def on_policy() -> bool:
        return False

    @staticmethod
    def supports_continuous() -> bool:
        return False  # argmax over actions needs a finite action set

    def __init__(self, cfg: DQNConfig, network_cfg, observation_shape, action_spec, device):
        super().__init__(cfg, network_cfg, observation_shape, action_spec, device)
        dropout = cfg.dropout if cfg.exploration == Exploration.dropout else 0.0
        net = build_network(network_cfg, observation_shape, int(action_spec.space.n), "action_value", dropout=dropout)
        self.qnet = QValueActor(net, in_keys=list(net.in_keys), spec=action_spec).to(device)
        if cfg.exploration == Exploration.egreedy:
            self.egreedy = EGreedyModule(
                action_spec, eps_init=cfg.eps_start, eps_end=cfg.eps_end, annealing_num_steps=cfg.eps_frames
            ).to(device)
            self.collect_policy = TensorDictSequential(self.qnet, self.egreedy)
        else:
            self.egreedy = None
            self.collect_policy = self.qnet  # greedy; dropout active in train mode explores
        self.loss = DQNLoss(
            self.qnet,
            action_space=action_spec,
            delay_value=cfg.target_network,
            double_dqn=cfg.double_dqn and cfg.target_network,
            loss_function=cfg.loss_function,
        )
        self.loss.make_value_estimator(ValueEstimators.TD0, gamma=cfg.gamma)
        self.target_updater = None
        if cfg.target_network:
            # HardUpdate copies on the call *after* its counter reaches the interval (every
            # interval + 1 calls; tests/algorithms/test_algos_dqn.py), hence the - 1
            self.target_updater = (
                SoftUpdate(self.loss, tau=cfg.tau)
                if cfg.tau > 0
                else HardUpdate(self.loss, value_network_update_interval=max(0, cfg.target_update_interval - 1))
            )
        self.optimizer = make_adam(self.loss.parameters(), cfg.lr)

    def modules(self):
        return {"loss": self.loss}  # holds the Q-network and its target copy

    def optimizers(self):
        return {"optimizer": self.optimizer}

    def extra_state(self):
        # HardUpdate's step counter is no module state: without it a resumed run copies the target at other steps
        counter = getattr(self.target_updater, "counter", None)
        return {
            "frames_seen": self.frames_seen,
            "eps": None if self.egreedy is None else self.egreedy.eps.clone(),
            "target_update_counter": counter,
        }

    def load_extra_state(self, state):
        self.frames_seen = state["frames_seen"]
        if self.egreedy is not None:
            self.egreedy.eps.copy_(state["eps"])
        if state.get("target_update_counter") is not None and isinstance(self.target_updater, HardUpdate):
            self.target_updater.counter = state["target_update_counter"]

    def update(self, batch: TensorDictBase, replay_buffer) -> dict[str, float]:
        cfg = self.cfg
        if not self.store_batch(batch, replay_buffer):
            return {}
        if self.egreedy is not None:
            # EGreedyModule.step(n) loops n times: anneal once per batch, in batch units instead
            self.egreedy.annealing_num_steps = max(1.0, cfg.eps_frames / batch.numel())
            self.egreedy.step(1)
        total = 0.0
        params = list(self.loss.parameters())
        for _ in range(cfg.updates_per_batch):
            sample = replay_buffer.sample(cfg.batch_size)
            loss = self.loss(sample)["loss"]
            clip_and_step(loss, params, self.optimizer, cfg.max_grad_norm)
            if self.target_updater is not None:
                self.target_updater.step()
            total += float(loss.detach())
        logs = {"loss_q": total / cfg.updates_per_batch}
        if self.egreedy is not None:
            logs["epsilon"] = float(self.egreedy.eps)
        return logs
