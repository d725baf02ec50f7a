"""A replay's episodes: `Replayer` plays greedy episodes of an algorithm's policy on one env copy
and keeps, per step, what a replay draws (observation, scene, action, reward, value estimates)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np
import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from torchrl.data import OneHot
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp

from unified.envs.base import innermost_env, replay_names
from unified.episodes.scenes import Scene, scene_for

DEFAULT_MAX_STEPS = 10_000  # an episode still running after this many steps is cut (and says so)


def steps_per_second(env: EnvBase) -> float:
    """The env's own pace (for playback), 30 where it has none."""
    base = innermost_env(env)
    for seconds in (
        getattr(getattr(base, "cfg", None), "dt", None),  # Driving
        getattr(base, "tau", None),
    ):  # CartPole
        if isinstance(seconds, (int, float)) and seconds > 0:
            return 1.0 / seconds
    cfg = getattr(base, "cfg", None)
    if hasattr(cfg, "frame_skip") and hasattr(base, "model"):  # BallBalance
        return 1.0 / (cfg.frame_skip * base.model.opt.timestep)
    if hasattr(base, "envs") and hasattr(base.envs[0], "control_timestep"):  # dm_control
        return 1.0 / (base.envs[0].control_timestep() * getattr(cfg, "action_repeat", 1))
    fps = getattr(getattr(base, "_env", None), "metadata", {}).get("render_fps")
    return float(fps) if fps else 30.0


# ---------------------------------------------------------------------------------------- episodes
@dataclass
class Layout:
    """What a replay of this env and algorithm holds (fixed for a recording)."""

    scene: Optional[Scene]
    image_observation: bool  # True: [C, H, W] frames; False: a vector
    frame_stack: int
    observation_names: list[str]
    action_names: list[str]  # discrete: one per action; continuous: one per dimension
    discrete: bool
    value_label: Optional[str]  # what /replay/value holds: "V(s)", "max_a Q(s, a)", "Q(s, a)" or None
    q_values: bool  # /replay/q_values: a bar chart of Q(s, .) (DQN)
    action_probs: bool  # /replay/policy: a bar chart of the policy's action probabilities
    fps: float
    goal_keys: list[str] = field(default_factory=list)  # a goal env's: desired_goal, achieved_goal (/replay/goal/KEY)
    goal_sizes: list[int] = field(default_factory=list)  # each goal's length (2: a maze's x, y; 3: a Fetch position)


@dataclass
class Step:
    observation: np.ndarray  # what the policy was given (frames stacked, as the env hands them)
    scene: Any  # the scene's snapshot before the action
    action: np.ndarray
    reward: float
    value: Optional[float] = None
    q_values: Optional[np.ndarray] = None
    action_probs: Optional[np.ndarray] = None
    goals: dict = field(default_factory=dict)  # a goal env's goals of copy 0 before the action: {key: vector}
    success: Optional[bool] = None  # the env's is_success after the action (goal envs)


@dataclass
class Episode:
    index: int
    seed: Optional[int]  # the env was seeded with this just before; None: it went on from the previous episode
    layout: Layout
    steps: list[Step] = field(default_factory=list)
    final_observation: Optional[np.ndarray] = None
    final_goals: dict = field(default_factory=dict)
    final_scene: Any = None  # None where the env resets itself on done (gymnasium autoreset)
    end: str = ""  # "terminated", "truncated" or "cut at max_steps=N"

    @property
    def episode_return(self) -> float:
        return float(sum(s.reward for s in self.steps))


class ValueProbe:
    """What the algorithm thinks of a state: V(s) from an actor-critic's critic, Q(s, .) from a
    Q-network's "action_value", Q(s, a) from an off-policy actor-critic's critic(s), and the action
    probabilities of a categorical policy ("logits"). Reads the algorithm's modules, never trains."""

    def __init__(self, algo, network_cfg):
        from unified.networks import is_recurrent

        self.state_value = None
        critic = getattr(algo, "critic", None)
        if (
            critic is not None
            and "state_value" in getattr(critic, "out_keys", ())
            and not is_recurrent(network_cfg)
            and any(True for _ in critic.parameters())
        ):  # a recurrent critic would need its own hidden state
            self.state_value = critic
        self.q_nets = []  # (module, params): DDPG's critic, TD3's / SAC's twin critics (their minimum is used)
        loss = getattr(algo, "loss", None)
        for name in ("value_network", "qvalue_network"):
            net, params = getattr(loss, name, None), getattr(loss, f"{name}_params", None)
            if net is not None and params is not None and "state_action_value" in net.out_keys:
                self.q_nets = (
                    [(net, params[i]) for i in range(params.batch_size[0])] if params.batch_size else [(net, params)]
                )

    def __call__(self, td: TensorDictBase) -> tuple[Optional[float], Optional[np.ndarray], Optional[np.ndarray]]:
        """(value, Q-values, action probabilities) of copy 0, after the policy wrote its action."""
        value = q_values = probs = None
        if "action_value" in td.keys():
            q_values = _numpy(td.get("action_value")[0]).astype(np.float64)
            value = float(q_values.max())
        elif self.state_value is not None:
            value = float(self.state_value(td.select(*self.state_value.in_keys).clone()).get("state_value")[0].sum())
        elif self.q_nets:
            qs = []
            for net, params in self.q_nets:
                with params.to_module(net):
                    qs.append(float(net(td.select(*net.in_keys).clone()).get("state_action_value")[0].sum()))
            value = min(qs)
        if "logits" in td.keys():
            probs = _numpy(torch.softmax(td.get("logits")[0].double(), -1))
        return value, q_values, probs

    def label(self, td: TensorDictBase) -> Optional[str]:
        if "action_value" in td.keys():
            return "max_a Q(s, a)"
        if self.state_value is not None:
            return "V(s)"
        if self.q_nets:
            return "Q(s, a)" if len(self.q_nets) == 1 else f"min of {len(self.q_nets)} critics' Q(s, a)"
        return None


def _numpy(x: torch.Tensor) -> np.ndarray:
    return x.detach().cpu().numpy().copy()


GOAL_KEYS = ("desired_goal", "achieved_goal")  # what a replay shows of a goal env (unified.envs.robotics)


def _goals(td: TensorDictBase) -> dict:
    return {key: _numpy(td.get(key)[0]).reshape(-1) for key in GOAL_KEYS if key in td.keys()}


class Replayer:
    """Greedy episodes of an algorithm's policy on one env copy, with all a replay draws."""

    def __init__(self, env: EnvBase, algo, env_cfg, network_cfg, seed: int):
        from unified.common.specs import is_discrete, num_actions

        self.env, self.algo, self.seed = env, algo, int(seed)
        self.frame_stack = int(getattr(env_cfg, "frame_stack", 1) or 1)
        self.observation_names, self.action_names = replay_names(env)  # what its env family calls them (or None)
        self.scene = scene_for(env)
        self.probe = ValueProbe(algo, network_cfg)
        self.discrete = is_discrete(algo.action_spec)
        self.one_hot = isinstance(algo.action_spec, OneHot)
        self.n_actions = num_actions(algo.action_spec)
        self.layout: Optional[Layout] = None
        self.reseed()

    @classmethod
    def build(cls, cfg: DictConfig, algo, device: torch.device, seed: int, statistics=None) -> "Replayer":
        """A replayer on its own single env copy of `cfg.env` (with the policy's transforms); statistics: the
        training env's Normalization (env.normalize_obs), read frozen."""
        from unified.envs import make_env
        from unified.envs.base import with_policy_transforms

        env = with_policy_transforms(
            make_env(cfg.env, 1, device, seed, statistics=statistics, training=False), algo.collect_policy
        )
        return cls(env, algo, cfg.env, cfg.network, seed)

    def reseed(self, seed: Optional[int] = None) -> None:
        """The next episode starts as the first did (training replays: one start state each time)."""
        self.seed = self.seed if seed is None else int(seed)
        self.env.set_seed(self.seed)
        self._seeded = True

    def _layout(self, observation: np.ndarray, td: TensorDictBase) -> Layout:
        image = observation.ndim == 3
        names = self.observation_names
        size = int(np.prod(observation.shape))
        if image or names is None or size != len(names) * self.frame_stack:
            names = [f"obs[{i}]" for i in range(size)] if not image else []
        elif self.frame_stack > 1:  # CatFrames: oldest first
            names = [
                f"{n}[t-{self.frame_stack - 1 - k}]" if k < self.frame_stack - 1 else n
                for k in range(self.frame_stack)
                for n in names
            ]
        actions = self.action_names
        if not self.discrete or actions is None or len(actions) != self.n_actions:
            actions = (
                [f"action {i}" for i in range(self.n_actions)]
                if self.discrete
                else [f"a[{i}]" for i in range(self.n_actions)]
            )
        return Layout(
            scene=self.scene,
            image_observation=image,
            frame_stack=self.frame_stack,
            observation_names=names,
            action_names=actions,
            discrete=self.discrete,
            value_label=self.probe.label(td),
            q_values="action_value" in td.keys(),
            action_probs="logits" in td.keys(),
            fps=steps_per_second(self.env),
            goal_keys=[key for key in GOAL_KEYS if key in td.keys()],
            goal_sizes=[int(td.get(key)[0].numel()) for key in GOAL_KEYS if key in td.keys()],
        )

    def episode(self, index: int = 0, max_steps: int = DEFAULT_MAX_STEPS) -> Episode:
        """Plays one episode greedily (dropout off), from wherever the env's generator stands."""
        policy = self.algo.collect_policy
        was_training = policy.training
        policy.eval()
        episode = None
        try:
            with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
                td = self.env.reset()
                for _ in range(max_steps):
                    observation = _numpy(td.get("observation")[0])
                    goals = _goals(td)
                    snapshot = self.scene.snapshot() if self.scene is not None else None
                    td = policy(td)
                    if episode is None:
                        self.layout = self.layout or self._layout(observation, td)
                        episode = Episode(index, self.seed if self._seeded else None, self.layout)
                        self._seeded = False
                    value, q_values, probs = self.probe(td)
                    action = _numpy(td.get("action")[0])
                    if self.one_hot:
                        action = np.asarray(action.argmax(-1))
                    td = self.env.step(td)
                    nxt = td.get("next")
                    success = nxt.get("is_success", None)
                    episode.steps.append(
                        Step(
                            observation,
                            snapshot,
                            action,
                            float(nxt.get("reward")[0].sum()),
                            value,
                            q_values,
                            probs,
                            goals,
                            None if success is None else bool(success[0].any()),
                        )
                    )
                    if bool(nxt.get("done")[0].any()):
                        episode.end = (
                            "terminated" if bool(nxt.get("terminated", nxt.get("done"))[0].any()) else "truncated"
                        )
                        break
                    td = step_mdp(td)
                else:
                    episode.end = f"cut at max_steps={max_steps}"
                    nxt = td  # after step_mdp: the state the next action would see
                episode.final_observation = _numpy(nxt.get("observation")[0])
                episode.final_goals = _goals(nxt)
                if self.scene is not None and (self.scene.survives_done or episode.end.startswith("cut")):
                    episode.final_scene = self.scene.snapshot()
        finally:
            policy.train(was_training)
        return episode
