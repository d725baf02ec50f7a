"""fast=true against fast=false, end to end: a few batches of learning with each hand-written fast path
(unified.fast.acting, unified.fast.losses) and with the TorchRL modules fast=false
builds instead end, from the same seed, with the same parameters (to float tolerance).

The loops below collect as the experiment's collector does (ExplorationType.RANDOM) and learn with
`update`. They do not go through the collector itself: its constructor calls the policy once outside
any exploration type, where the CategoricalSampler draws an action (one multinomial draw from the
global RNG) and TorchRL's ProbabilisticActor acts greedily (none), so whole runs of a discrete
feed-forward policy with fast=true and fast=false see shifted random streams. The last test runs the
experiment itself for SAC, whose pieces draw alike there.
"""

from __future__ import annotations

import pytest
import torch
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp
from torchrl.modules import LSTMModule
from torchrl.objectives import DDPGLoss, DQNLoss, SACLoss, SoftUpdate, TD3Loss

from unified.algorithms import ALGORITHMS
from unified.algorithms.ddpg import EpisodicOUNoise
from unified.envs import make_env
from unified.envs.base import with_policy_transforms
from unified.fast.acting import (
    CategoricalSampler,
    EGreedyQPolicy,
    FramePool,
    GaussianNoisePolicy,
    OUNoiseStep,
    StepLSTMModule,
    TanhNormalSampler,
)
from unified.fast.losses import FastDDPGLoss, FastDQNLoss, FastSACLoss, FastTD3Loss, ForeachSoftUpdate

from conftest import TINY, build_agent, compose_config, run_config

CPU = torch.device("cpu")
CARTPOLE = ["env=cartpole", "env.num_envs=4"]
PENDULUM = ["env=gym", "env.id=Pendulum-v1", "env.num_envs=4"]
CATCH = [
    "env=catch",
    "env.size=80",
    "env.num_envs=4",
    "network=cnn",
    "network.encoder=nips",
    "network.downsample=2",
    "network.hidden=[32]",
]
OFF_POLICY = [
    "algo.learning_starts=16",
    "algo.steps_per_batch=8",
    "algo.batch_size=16",
    "algo.updates_per_batch=3",
    "algo.tau=0.1",
]


def has(module: nn.Module, cls: type) -> bool:
    return any(type(m) is cls for m in module.modules())


# piece -> (algo, overrides, whether an agent uses the fast piece, whether it uses the stock one)
CASES = {
    "CategoricalSampler": (
        "ppo",
        CARTPOLE,
        lambda a: isinstance(getattr(a.collect_policy, "module", None), CategoricalSampler),
        lambda a: a.collect_policy is a.actor,
    ),
    "TanhNormalSampler": (
        "ppo",
        [*PENDULUM, "algo.steps_per_batch=16"],
        lambda a: isinstance(a.collect_policy, TanhNormalSampler),
        lambda a: a.collect_policy is a.actor,
    ),
    "StepLSTMModule": (
        "ppo",
        [
            *CARTPOLE,
            "network=lstm",
            "network.hidden_size=16",
            "network.hidden=[16]",
            "algo.epochs=2",
            "algo.steps_per_batch=16",
        ],
        lambda a: has(a.actor, StepLSTMModule) and has(a.critic, StepLSTMModule),
        lambda a: has(a.actor, LSTMModule) and not has(a.actor, StepLSTMModule),
    ),
    "FramePool+ForeachSoftUpdate(dqn)": (
        "dqn",
        [*CATCH, "algo.learning_starts=32", "algo.tau=0.05"],
        lambda a: has(a.qnet, FramePool) and type(a.target_updater) is ForeachSoftUpdate,
        lambda a: has(a.qnet, nn.AvgPool2d) and type(a.target_updater) is SoftUpdate,
    ),
    "FastDQNLoss+EGreedyQPolicy": (
        "dqn",
        [
            *CARTPOLE,
            "algo.learning_starts=16",
            "algo.batch_size=16",
            "algo.updates_per_batch=3",
            "algo.target_update_interval=2",
            "algo.eps_frames=64",
        ],
        lambda a: type(a.loss) is FastDQNLoss and isinstance(a.collect_policy, EGreedyQPolicy),
        lambda a: type(a.loss) is DQNLoss and not isinstance(a.collect_policy, EGreedyQPolicy),
    ),
    "FastDQNLoss(double, dropout)": (
        "dqn",
        [
            *CARTPOLE,
            "algo.learning_starts=16",
            "algo.batch_size=16",
            "algo.updates_per_batch=3",
            "algo.double_dqn=true",
            "algo.exploration=dropout",
            "algo.loss_function=smooth_l1",
            "algo.tau=0.1",
        ],
        lambda a: type(a.loss) is FastDQNLoss,
        lambda a: type(a.loss) is DQNLoss,
    ),
    "FastDDPGLoss+OU": (
        "ddpg",
        [*PENDULUM, *OFF_POLICY],
        lambda a: type(a.loss) is FastDDPGLoss and type(a.noise) is OUNoiseStep,
        lambda a: (
            type(a.loss) is DDPGLoss and type(a.noise) is EpisodicOUNoise and type(a.target_updater) is SoftUpdate
        ),
    ),
    "FastTD3Loss+GaussianNoisePolicy": (
        "td3",
        [*PENDULUM, *OFF_POLICY],
        lambda a: type(a.loss) is FastTD3Loss and isinstance(a.collect_policy, GaussianNoisePolicy),
        lambda a: type(a.loss) is TD3Loss and not isinstance(a.collect_policy, GaussianNoisePolicy),
    ),
    "FastSACLoss+TanhNormalSampler": (
        "sac",
        [*PENDULUM, *OFF_POLICY],
        lambda a: type(a.loss) is FastSACLoss and isinstance(a.collect_policy, TanhNormalSampler),
        lambda a: type(a.loss) is SACLoss and a.collect_policy is a.actor,
    ),
}


def train(algo: str, overrides: list[str], fast: bool, batches: int = 3):
    """The agent after `batches` collected batches and updates, from seed 0; and its initial parameters."""
    torch.manual_seed(0)
    cfg = compose_config([f"algo={algo}", *overrides])
    env = make_env(cfg.env, cfg.env.num_envs, CPU, 0)
    obs_shape = tuple(env.observation_spec["observation"].shape[len(env.batch_size) :])
    agent = build_agent(
        ALGORITHMS[algo].target, cfg.algo, cfg.network, obs_shape, env.action_spec_unbatched, CPU, fast=fast
    )
    initial = {k: v.clone() for k, v in _flat(agent.state_dict()["modules"])}
    env = with_policy_transforms(env, agent.collect_policy)
    buffer = agent.make_replay_buffer(CPU) if agent.replay_buffer_size() > 0 else None
    td = env.reset()
    for _ in range(batches):
        with torch.no_grad(), set_exploration_type(ExplorationType.RANDOM):
            batch = env.rollout(
                cfg.algo.steps_per_batch,
                agent.collect_policy,
                break_when_any_done=False,
                auto_reset=False,
                tensordict=td,
            )
        td = step_mdp(batch[..., -1])
        if td["done"].any():
            td = env.reset(td)
        agent.update(batch, buffer)
    return agent, initial


def _flat(modules: dict):
    return [(f"{name}.{key}", value) for name, state in modules.items() for key, value in state.items()]


@pytest.mark.parametrize("piece", list(CASES))
def test_training_with_the_fast_path_ends_with_the_stock_paths_parameters(piece):
    algo, overrides, uses_fast, uses_stock = CASES[piece]
    (fast, initial), (stock, _) = (train(algo, overrides, fast) for fast in (True, False))
    assert uses_fast(fast) and not uses_stock(fast) and uses_stock(stock) and not uses_fast(stock)
    ours, theirs = dict(_flat(fast.state_dict()["modules"])), dict(_flat(stock.state_dict()["modules"]))
    assert sorted(ours) == sorted(theirs)
    assert any(not torch.equal(ours[k], initial[k]) for k in ours)  # it learned something
    for key in ours:
        torch.testing.assert_close(ours[key], theirs[key], msg=key)


def test_the_experiment_builds_what_fast_asks_for_and_sac_runs_agree(tmp_path):
    """cfg.fast reaches the algorithm the experiment builds; SAC's fast loss and soft update, through
    the experiment's own collector and replay buffer, end with TorchRL's parameters."""
    from unified.loop import checkpoint as ckpt
    from unified.loop.experiment import Experiment

    overrides = ["experiment=pendulum_sac", "algo.learning_starts=64", "algo.batch_size=32", *TINY, "train.frames=256"]
    for fast in (True, False):
        algo = Experiment(compose_config([*overrides, f"fast={str(fast).lower()}"]), tmp_path / f"built_{fast}").algo
        assert type(algo.loss) is (FastSACLoss if fast else SACLoss)
    states = []
    for fast in ("true", "false"):
        run_config([*overrides, f"fast={fast}", "seed=2"], tmp_path / fast)
        states.append(ckpt.read_checkpoint(ckpt.find_checkpoint(tmp_path / fast))[1]["algorithm"]["modules"]["loss"])
    assert sorted(states[0]) == sorted(states[1])
    for key in states[0]:
        torch.testing.assert_close(states[0][key], states[1][key], msg=key)
