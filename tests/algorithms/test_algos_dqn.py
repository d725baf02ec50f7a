"""DQN's target network lags by the hard-update rule (frozen between updates, a copy at each) or by
the soft one (fast=true: ForeachSoftUpdate; fast=false: TorchRL's SoftUpdate)."""

from __future__ import annotations

import pytest
import torch
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from unified.algorithms import ALGORITHMS
from unified.envs import make_env

from conftest import build_agent, compose_config

CPU = torch.device("cpu")


def one_step_agent(*overrides: str, fast: bool | None = None):
    """cartpole_dqn learning from the first frame, one gradient step of 32 per update (fast: the
    run's `fast` unless given); its buffer and a batch."""
    cfg = compose_config(
        [
            "experiment=cartpole_dqn",
            "algo.learning_starts=0",
            "algo.updates_per_batch=1",
            "algo.batch_size=32",
            "env.num_envs=2",
            *overrides,
        ]
    )
    env = make_env(cfg.env, 2, CPU, 0)
    agent = build_agent(
        ALGORITHMS["dqn"].target,
        cfg.algo,
        cfg.network,
        (4,),
        env.action_spec_unbatched,
        CPU,
        fast=cfg.fast if fast is None else fast,
    )
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(1000), batch_size=32)
    return agent, buffer, env.rollout(32, agent.collect_policy)


def test_hard_target_update_copies_every_interval_and_is_frozen_in_between():
    interval = 3
    agent, buffer, batch = one_step_agent(f"algo.target_update_interval={interval}")
    loss = agent.loss

    def weights(params):
        return {k: v.detach().clone() for k, v in params.items(True, True) if k[-1] == "weight"}

    target_at_start = weights(loss.target_value_network_params)
    for step in range(1, 2 * interval + 1):
        agent.update(batch, buffer)  # one gradient step each
        online, target = weights(loss.value_network_params), weights(loss.target_value_network_params)
        for key in online:
            if step % interval == 0:
                assert torch.equal(target[key], online[key]), f"step {step}: the target is not a copy"
            else:
                assert not torch.equal(target[key], online[key]), f"step {step}: the target follows the online net"
        if step < interval:
            assert all(torch.equal(target[k], target_at_start[k]) for k in target)  # frozen until the first update


def test_without_a_target_network_the_loss_bootstraps_from_the_online_net():
    cfg = compose_config(["algo=dqn", "algo.target_network=false", "env=cartpole"])
    env = make_env(cfg.env, 1, CPU, 0)
    agent = build_agent(
        ALGORITHMS["dqn"].target, cfg.algo, cfg.network, (4,), env.action_spec_unbatched, CPU, fast=cfg.fast
    )
    assert agent.target_updater is None and not agent.loss.delay_value


@pytest.mark.parametrize("fast", [True, False])
def test_soft_target_update_follows_the_polyak_rule(fast):
    from torchrl.objectives import SoftUpdate

    from unified.fast.losses import ForeachSoftUpdate

    tau = 0.1
    agent, buffer, batch = one_step_agent(f"algo.tau={tau}", fast=fast)
    assert type(agent.target_updater) is (ForeachSoftUpdate if fast else SoftUpdate)
    loss = agent.loss
    for _ in range(3):
        before, online_before = loss.target_value_network_params.clone(), loss.value_network_params.detach().clone()
        agent.update(batch, buffer)  # one gradient step, then the soft update
        online, target = loss.value_network_params.detach(), loss.target_value_network_params
        weights = [k for k in online.keys(True, True) if k[-1] == "weight"]
        assert weights
        for key in weights:
            assert not torch.equal(online[key], online_before[key])
            torch.testing.assert_close(target[key], (1 - tau) * before[key] + tau * online[key])
            assert not torch.allclose(target[key], online[key])  # it lags behind
