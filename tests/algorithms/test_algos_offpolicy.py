"""DDPG, TD3 and SAC: they learn Pendulum-v1, their target networks lag by the soft-update rule,
DDPG's Ornstein-Uhlenbeck noise is temporally correlated and restarts with each episode, and their
fast losses (fast=true) compute what TorchRL's (fast=false) do."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from unified.algorithms import ALGORITHMS
from unified.envs import make_env
from unified.envs.base import with_policy_transforms

from conftest import TINY, build_agent, compose_config, run_config

CPU = torch.device("cpu")
ALGOS = ["ddpg", "td3", "sac"]
TARGETS = {
    "ddpg": ["actor_network", "value_network"],
    "td3": ["actor_network", "qvalue_network"],
    "sac": ["qvalue_network"],
}


def build(algo: str, *overrides: str, num_envs: int = 1, fast: bool | None = None):
    """The preset's algorithm (fast: the run's `fast` unless given) and a training env with the
    transforms the experiment adds."""
    cfg = compose_config([f"experiment=pendulum_{algo}", *overrides])
    env = make_env(cfg.env, num_envs, CPU, cfg.seed)
    agent = build_agent(
        ALGORITHMS[algo].target,
        cfg.algo,
        cfg.network,
        (3,),
        env.action_spec_unbatched,
        CPU,
        fast=cfg.fast if fast is None else fast,
    )
    return agent, with_policy_transforms(env, agent.collect_policy)


def stock_twin(agent, algo: str, *overrides: str):
    """`agent` built with fast=false (TorchRL's own loss and soft update), holding the same
    parameters, targets and optimiser states."""
    twin, _ = build(algo, *overrides, fast=False)
    twin.load_state_dict(agent.state_dict())
    return twin


# ---------------------------------------------------------------------------------- learning
# Budgets are ~2x the frames seeds 0-2 needed while tuning (DDPG 6-7k, TD3 9-10k, SAC 6k frames). Each evaluation
# is 5 whole episodes (200 steps each), the target on their mean return: 5 envs side by side, not one env for
# 1000 steps, which costs 5x the policy calls (seeds 0-2 then stop at DDPG 7k, TD3 13k, SAC 7-8k frames).
@pytest.mark.learning
@pytest.mark.parametrize(
    "algo, frames",
    [
        pytest.param("ddpg", 15_000, marks=pytest.mark.long),  # make test-long: CI runs SAC's, the cheapest to learn
        pytest.param("td3", 20_000, marks=pytest.mark.long),
        ("sac", 15_000),
    ],
)
def test_reaches_minus_300_on_pendulum_v1(tmp_path, algo, frames):
    summary = run_config(
        [
            f"experiment=pendulum_{algo}",
            f"train.frames={frames}",
            "eval.every=1000",
            "eval.steps=200",
            "env.eval_num_envs=5",
            "train.stop_at_target=eval",
            "checkpoint.every=1000000",
            "progress=none",
            "seed=0",
        ],
        tmp_path / "run",
    )
    assert summary["eval"]["max_episode_return"] >= -300, summary["eval"]
    assert summary["target_return"]["eval"] is not None and summary["frames"] < frames  # stopped by the target


# ---------------------------------------------------------------------------------- target networks
@pytest.mark.parametrize("fast", [True, False])
@pytest.mark.parametrize("algo", ALGOS)
def test_targets_follow_the_soft_update_rule(algo, fast):
    """With ForeachSoftUpdate (fast) and TorchRL's SoftUpdate alike."""
    from torchrl.objectives import SoftUpdate

    from unified.fast.losses import ForeachSoftUpdate

    tau = 0.1
    agent, env = build(
        algo, f"algo.tau={tau}", "algo.learning_starts=0", "algo.updates_per_batch=1", "algo.batch_size=32", fast=fast
    )
    assert type(agent.target_updater) is (ForeachSoftUpdate if fast else SoftUpdate)
    batch = env.rollout(64, agent.collect_policy)  # [num_envs, T], as the collector gives it
    buffer = _buffer(agent)
    loss = agent.loss
    before = {n: getattr(loss, f"target_{n}_params").clone() for n in TARGETS[algo]}
    online_before = {n: getattr(loss, f"{n}_params").detach().clone() for n in TARGETS[algo]}
    agent.update(batch, buffer)
    for name in TARGETS[algo]:
        online, target = getattr(loss, f"{name}_params").detach(), getattr(loss, f"target_{name}_params")
        weights = [k for k in online.keys(True, True) if k[-1] == "weight"]
        assert weights
        for key in weights:
            assert not torch.equal(online[key], online_before[name][key]), f"{name}.{key} was not trained"
            torch.testing.assert_close(target[key], (1 - tau) * before[name][key] + tau * online[key])
            assert not torch.allclose(target[key], online[key])  # it lags behind the online network


def _buffer(agent):
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    return TensorDictReplayBuffer(
        storage=LazyTensorStorage(agent.replay_buffer_size()), batch_size=agent.cfg.batch_size
    )


# ---------------------------------------------------------------------------------- OU exploration
def test_ou_noise_is_temporally_correlated():
    torch.manual_seed(0)
    agent, _ = build("ddpg")
    td = TensorDict({"action": torch.zeros(1, 1), "is_init": torch.zeros(1, 1, dtype=torch.bool)}, [1])
    noise = []
    for _ in range(3000):
        td = agent.noise(td.set("action", torch.zeros(1, 1)))  # the noise alone: the actor's output held at 0
        noise.append(td["_ou_prev_noise"].item())
    x = torch.tensor(noise[100:])
    lag1 = torch.corrcoef(torch.stack([x[:-1], x[1:]]))[0, 1]
    theta_dt = agent.cfg.ou_theta * agent.cfg.ou_dt
    assert lag1 > 0.5, lag1  # white noise would give ~0
    assert abs(lag1 - (1 - theta_dt)) < 0.1, lag1  # the OU process's own autocorrelation


def test_ou_noise_restarts_at_each_episode_start():
    """Through the env the experiment builds (InitTracker + the noise's primer): the process is back
    at step 1, and its noise independent of the past episode, on each episode's first step."""
    agent, env = build("ddpg")
    rollout = env.rollout(450, agent.collect_policy, break_when_any_done=False)[0]  # Pendulum: 200-step episodes
    starts = rollout["is_init"].squeeze(-1)
    assert starts.nonzero().squeeze(-1).tolist() == [0, 200, 400]
    steps = rollout["_ou_steps"]
    assert (steps[starts] == 1).all() and (steps[~starts] > 1).all()

    # the first noise of an episode is a fresh draw: the same whatever the noise was before
    first = []
    for previous in (0.0, 5.0):
        td = TensorDict(
            {
                "observation": torch.zeros(1, 3),
                "is_init": torch.ones(1, 1, dtype=torch.bool),
                "_ou_prev_noise": torch.full((1, 1), previous),
                "_ou_steps": torch.full((1,), 99),
            },
            [1],
        )
        torch.manual_seed(0)
        first.append(agent.noise(agent.actor(td))["_ou_prev_noise"])
    torch.testing.assert_close(first[0], first[1])
    assert first[0].abs().item() < 3 * agent.cfg.ou_sigma * agent.cfg.ou_dt**0.5  # one step from zero, not 5


@pytest.mark.parametrize("fast", [True, False])
def test_ou_noise_fast_path_matches_torchrl(fast):
    """OUNoiseStep writes out TorchRL's OU step (fast=true; fast=false: EpisodicOUNoise, TorchRL's step): the
    same noise, steps and clamped actions as OrnsteinUhlenbeckProcessModule (safe) from the same seed,
    restarts included."""
    from torchrl.data import Bounded
    from torchrl.modules import OrnsteinUhlenbeckProcessModule

    from unified.algorithms.ddpg import EpisodicOUNoise
    from unified.fast import accelerate_modules

    spec = Bounded(-1.0, 1.0, shape=(3, 2))
    kwargs = dict(eps_init=1.0, eps_end=1.0, theta=0.15, sigma=0.6, dt=1.0)
    ours, theirs = EpisodicOUNoise(spec, **kwargs), OrnsteinUhlenbeckProcessModule(spec, safe=True, **kwargs)
    if fast:
        assert accelerate_modules(ours) == ["OUNoiseStep"]
    state = TensorDict({"_ou_prev_noise": torch.zeros(3, 2), "_ou_steps": torch.zeros(3, dtype=torch.long)}, [3])
    outs = {}
    for name, module in (("ours", ours), ("theirs", theirs)):
        torch.manual_seed(0)
        td, seen = state.clone(), []
        for t in range(12):
            is_init = torch.tensor([[t == 0], [t % 5 == 0], [False]])
            td = module(td.set("action", torch.full((3, 2), 0.9)).set("is_init", is_init))
            seen.append(td.select("action", "_ou_prev_noise", "_ou_steps").clone())
        outs[name] = torch.stack(seen)
    assert (outs["ours"]["action"].abs() == 1.0).any()  # some actions were clamped
    assert (outs["ours"] == outs["theirs"]).all()
    # without exploration: no noise, but the action is still clamped to the spec, as TorchRL's safe hook does
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    with set_exploration_type(ExplorationType.DETERMINISTIC):
        held = {
            name: module(
                state.clone().set("action", torch.full((3, 2), 1.5)).set("is_init", torch.zeros(3, 1, dtype=torch.bool))
            )
            for name, module in (("ours", ours), ("theirs", theirs))
        }
    assert (held["ours"]["action"] == 1.0).all() and (held["ours"] == held["theirs"]).all()


# ---------------------------------------------------------------------------------- DDPG's loss
def assert_same_losses_and_grads(ours, theirs) -> dict:
    """Two (losses, {parameter name: gradient}) pairs agree; returns the gradients."""
    (our_losses, our_grads), (their_losses, their_grads) = ours, theirs
    torch.testing.assert_close(our_losses, their_losses)
    assert sorted(our_grads) == sorted(their_grads)
    for name in our_grads:
        torch.testing.assert_close(our_grads[name], their_grads[name], msg=name)
    return our_grads


def move_apart(*param_sets) -> None:
    """Targets apart from the online networks (they start as copies)."""
    with torch.no_grad():
        for params in param_sets:
            for value in params.values(True, True):
                value.add_(0.05 * torch.randn_like(value))


def test_fast_ddpg_loss_matches_torchrl_ddpg_loss():
    """FastDDPGLoss (fast=true) computes what DDPGLoss (fast=false) does: the same losses and the same
    gradient for every parameter, with targets apart from the online networks, after the targets and
    the critic moved (soft update, optimiser step) and after a checkpoint load into a fresh agent."""
    from torchrl.objectives import DDPGLoss

    from unified.fast.losses import FastDDPGLoss

    overrides = ("algo.learning_starts=0", "algo.tau=0.5", "algo.batch_size=32")
    torch.manual_seed(0)
    agent, env = build("ddpg", *overrides, fast=True)
    batch = env.rollout(64, agent.collect_policy).reshape(-1)  # not under no_grad: its actions carry a graph
    # Pendulum only truncates (at 200 steps): mark some ends, terminal and truncated, by hand
    batch["next", "terminated"][::5] = True
    batch["next", "truncated"][::3] = True
    batch["next", "done"] = batch["next", "terminated"] | batch["next", "truncated"]

    def losses_and_grads(agent):
        loss = agent.loss
        for p in loss.parameters():
            p.grad = None
        out = loss(batch.clone())
        (out["loss_actor"] + out["loss_value"]).backward()
        grads = {n: p.grad.clone() for n, p in loss.named_parameters() if p.grad is not None}
        return torch.stack([out["loss_actor"].detach(), out["loss_value"].detach()]), grads

    def check(agent):
        twin = stock_twin(agent, "ddpg", *overrides)
        assert type(agent.loss) is FastDDPGLoss and type(twin.loss) is DDPGLoss
        grads = assert_same_losses_and_grads(losses_and_grads(agent), losses_and_grads(twin))
        assert any("actor" in n for n in grads) and any("value" in n for n in grads)

    move_apart(agent.loss.target_actor_network_params, agent.loss.target_value_network_params)
    check(agent)
    agent.update(env.rollout(64, agent.collect_policy), _buffer(agent))  # optimiser steps and a soft update
    check(agent)
    fresh, _ = build("ddpg", *overrides, fast=True)
    fresh.load_state_dict(agent.state_dict())
    check(fresh)
    torch.testing.assert_close(losses_and_grads(fresh)[0], losses_and_grads(agent)[0])


def test_fast_sac_loss_matches_torchrl_sac_loss():
    """FastSACLoss (fast=true) computes what SACLoss (version 2, fast=false) does: from the same random
    state, the same actions drawn, the same three losses, alpha, entropy and the same gradient for
    every parameter; with targets apart from the online critics, after optimiser steps, a soft update
    and a moved alpha, after a checkpoint load into a fresh agent, and on a deep copy."""
    import copy

    from torchrl.objectives import SACLoss

    from unified.fast.losses import FastSACLoss

    overrides = ("algo.learning_starts=0", "algo.tau=0.5", "algo.batch_size=32", "algo.alpha_lr=0.1")
    torch.manual_seed(0)
    agent, env = build("sac", *overrides, fast=True)
    batch = env.rollout(64, agent.collect_policy).reshape(-1).detach()
    batch["next", "terminated"][::5] = True  # Pendulum only truncates: mark some terminal ends by hand
    batch["next", "done"] = batch["next", "terminated"] | batch["next", "truncated"]
    keys = ["loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy"]

    def losses_and_grads(agent):
        loss = agent.loss
        for p in loss.parameters():
            p.grad = None
        torch.manual_seed(7)  # the same draws for both: the next-state action, then the actor's
        out = loss(batch.clone())
        (out["loss_actor"] + out["loss_qvalue"] + out["loss_alpha"]).backward()
        grads = {n: p.grad.clone() for n, p in loss.named_parameters() if p.grad is not None}
        return torch.stack([out[k].detach().reshape(()) for k in keys]), grads

    def check(agent):
        twin = stock_twin(agent, "sac", *overrides)
        assert type(agent.loss) is FastSACLoss and type(twin.loss) is SACLoss
        grads = assert_same_losses_and_grads(losses_and_grads(agent), losses_and_grads(twin))
        assert "log_alpha" in grads and any("actor" in n for n in grads) and any("qvalue" in n for n in grads)

    move_apart(agent.loss.target_qvalue_network_params)
    check(agent)
    agent.update(env.rollout(64, agent.collect_policy), _buffer(agent))  # optimiser steps, soft updates, alpha moves
    assert agent.loss.log_alpha.abs() > 0
    check(agent)
    fresh, _ = build("sac", *overrides, fast=True)
    fresh.load_state_dict(agent.state_dict())
    check(fresh)
    check(copy.deepcopy(agent))


def test_fast_td3_loss_matches_torchrl_td3_loss():
    """FastTD3Loss (fast=true) computes what TD3Loss (fast=false) does: from the same random state, the
    same smoothing noise, the same actor and critic losses (forward, and value_loss alone, as on the
    steps that leave the delayed actor alone) and the same gradient for every parameter; with targets
    apart from the online networks, after optimiser steps and soft updates, after a checkpoint load,
    and on a deep copy."""
    import copy

    from torchrl.objectives import TD3Loss

    from unified.fast.losses import FastTD3Loss

    overrides = ("algo.learning_starts=0", "algo.tau=0.5", "algo.batch_size=32", "algo.policy_delay=1")
    torch.manual_seed(0)
    agent, env = build("td3", *overrides, fast=True)
    batch = env.rollout(64, agent.collect_policy).reshape(-1).detach()
    batch["next", "terminated"][::5] = True  # Pendulum only truncates: mark some terminal ends by hand
    batch["next", "done"] = batch["next", "terminated"] | batch["next", "truncated"]

    def losses_and_grads(agent, value_only):
        loss = agent.loss
        for p in loss.parameters():
            p.grad = None
        torch.manual_seed(7)  # the same smoothing noise for both
        if value_only:
            losses = [loss.value_loss(batch.clone())[0]]
        else:
            out = loss(batch.clone())
            losses = [out["loss_actor"], out["loss_qvalue"]]
        sum(losses).backward()
        grads = {n: p.grad.clone() for n, p in loss.named_parameters() if p.grad is not None}
        return torch.stack([x.detach() for x in losses]), grads

    def check(agent):
        twin = stock_twin(agent, "td3", *overrides)
        assert type(agent.loss) is FastTD3Loss and type(twin.loss) is TD3Loss
        for value_only in (False, True):
            grads = assert_same_losses_and_grads(
                losses_and_grads(agent, value_only), losses_and_grads(twin, value_only)
            )
            assert any("qvalue" in n for n in grads) and any("actor" in n for n in grads) != value_only

    move_apart(agent.loss.target_actor_network_params, agent.loss.target_qvalue_network_params)
    check(agent)
    agent.update(env.rollout(64, agent.collect_policy), _buffer(agent))  # optimiser steps and soft updates
    check(agent)
    fresh, _ = build("td3", *overrides, fast=True)
    fresh.load_state_dict(agent.state_dict())
    check(fresh)
    check(copy.deepcopy(agent))


def test_foreach_soft_update_steps_as_torchrl_soft_update():
    """ForeachSoftUpdate (fast=true) moves every target as SoftUpdate (fast=false):
    target <- (1 - tau) target + tau online."""
    from torchrl.objectives import SoftUpdate

    from unified.fast.losses import ForeachSoftUpdate

    overrides = ("algo.learning_starts=0", "algo.tau=0.3")
    torch.manual_seed(0)
    agent, _ = build("td3", *overrides, fast=True)
    move_apart(agent.loss.target_actor_network_params, agent.loss.target_qvalue_network_params)
    twin = stock_twin(agent, "td3", *overrides)
    assert type(agent.target_updater) is ForeachSoftUpdate and type(twin.target_updater) is SoftUpdate
    before = {k: v.clone() for k, v in agent.loss.state_dict().items()}
    for _ in range(3):
        agent.target_updater.step()
        twin.target_updater.step()
    ours, theirs = agent.loss.state_dict(), twin.loss.state_dict()
    assert sorted(ours) == sorted(theirs)
    assert any("target" in k and not torch.equal(ours[k], before[k]) for k in ours)  # the targets moved
    for key in ours:
        torch.testing.assert_close(ours[key], theirs[key], msg=key)


# ---------------------------------------------------------------------------------- checkpoints
@pytest.mark.parametrize("algo", ALGOS)
def test_resume_restores_online_and_target_networks(tmp_path, algo):
    from unified.loop import checkpoint as ckpt
    from unified.loop.experiment import Experiment

    overrides = [f"experiment=pendulum_{algo}", *TINY, "algo.learning_starts=128", "algo.updates_per_batch=2"]
    run_config(overrides, tmp_path / "run")
    _, state = ckpt.read_checkpoint(ckpt.find_checkpoint(tmp_path / "run"))
    restored = Experiment(compose_config(overrides), tmp_path / "other")
    restored.load_weights(str(tmp_path / "run"), full=True)
    saved = state["algorithm"]["modules"]["loss"]
    assert any("target" in key for key in saved)
    for key, value in restored.algo.loss.state_dict().items():
        assert torch.equal(value, saved[key]), key
    summary = run_config([*overrides, "train.frames=1024", "resume=true"], tmp_path / "run")
    assert summary["frames"] >= 1024
