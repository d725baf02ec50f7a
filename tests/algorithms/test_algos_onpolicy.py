"""REINFORCE and A2C: Monte Carlo returns, the carry of open episodes, the replay variant,
checkpoints, and learning CartPole-v1 (the tiny runs per network x action type are in test_e2e.py)."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Categorical

from unified.algorithms.reinforce import Reinforce, monte_carlo_returns
from unified.common.errors import UserError
from unified.config.validation import validate

from conftest import TINY, build_agent, compose_config, run_config

STOP_AT_475 = ["train.stop_at_target=eval", "checkpoint.every=1000000", "progress=none", "seed=0"]


def test_monte_carlo_returns_match_a_hand_computation():
    gamma = 0.9
    # env 0: an episode ends at t=1, the next one is still open at the batch end; env 1: ends at t=3
    reward = torch.tensor([[1.0, 2.0, 3.0, 4.0], [1.0, 1.0, 1.0, 1.0]]).unsqueeze(-1)
    done = torch.tensor([[False, True, False, False], [False, False, False, True]]).unsqueeze(-1)
    returns, complete = monte_carlo_returns(reward, done, gamma)
    expected = torch.tensor(
        [
            [1 + gamma * 2, 2, 3 + gamma * 4, 4],  # the last two: a partial sum of the open episode
            [1 + gamma + gamma**2 + gamma**3, 1 + gamma + gamma**2, 1 + gamma, 1],
        ]
    )
    torch.testing.assert_close(returns.squeeze(-1), expected)
    assert complete.tolist() == [[True, True, False, False], [True, True, True, True]]


def _batch(algo: Reinforce, dones: list[list[int]], steps: int) -> TensorDict:
    """A [envs, steps] batch with the actor's actions, reward 1 and done at the given steps."""
    envs = len(dones)
    td = TensorDict({"observation": torch.randn(envs, steps, 4)}, batch_size=[envs, steps])
    with torch.no_grad():
        algo.actor(td)
    done = torch.zeros(envs, steps, 1, dtype=torch.bool)
    for env, ts in enumerate(dones):
        done[env, ts] = True
    td.set(
        "next",
        TensorDict(
            {
                "observation": torch.randn(envs, steps, 4),
                "reward": torch.ones(envs, steps, 1),
                "done": done,
                "terminated": done.clone(),
            },
            batch_size=[envs, steps],
        ),
    )
    return td


def test_reinforce_learns_each_finished_step_once_and_carries_open_episodes():
    cfg = compose_config(["algo=reinforce", "network=mlp"])
    algo = build_agent(Reinforce, cfg.algo, cfg.network, (4,), Categorical(2), torch.device("cpu"), fast=cfg.fast)
    # env 0 ends an episode at t=1; env 1 runs on: steps 0-1 of env 0 are learned, the rest waits
    first = algo.update(_batch(algo, [[1], []], 4))
    assert first["learned_steps"] == 2 and algo.carry.shape == (2, 4)
    # env 0 ends again at t=3 of this batch (7 of the carried sequence), env 1 at t=2 (6)
    second = algo.update(_batch(algo, [[3], [2]], 4))
    assert second["learned_steps"] == 6 + 7  # env 0: steps 2-7, env 1: steps 0-6
    assert algo.carry.shape == (2, 1) and algo.carry_learned.tolist() == [[True], [False]]  # env 1's open step 7
    idle = algo.update(_batch(algo, [[], []], 4))  # nothing finished: no gradient step
    assert idle["learned_steps"] == 0 and math.isnan(idle["loss_actor"])


def test_reinforce_min_learn_steps_waits_and_minibatches_split_one_pass():
    cfg = compose_config(["algo=reinforce", "network=mlp", "algo.min_learn_steps=6", "algo.minibatches=3"])
    algo = build_agent(Reinforce, cfg.algo, cfg.network, (4,), Categorical(2), torch.device("cpu"), fast=cfg.fast)
    # as in the test above, but the 2 finished steps of the first batch are too few: they wait
    first = algo.update(_batch(algo, [[1], []], 4))
    assert first["learned_steps"] == 0 and algo.carry.shape == (2, 4) and not algo.carry_learned.any()
    second = algo.update(_batch(algo, [[3], [2]], 4))
    assert second["learned_steps"] == 8 + 7  # env 0: steps 0-7 (the 2 that waited included), env 1: 0-6
    assert algo.carry.shape == (2, 1) and algo.carry_learned.tolist() == [[True], [False]]
    steps = {int(state["step"]) for state in algo.actor_optimizer.state.values()}
    assert steps == {3}  # one Adam step per minibatch, none for the batch that waited
    with pytest.raises(UserError, match="minibatches"):
        Reinforce(
            compose_config(["algo=reinforce", "network=lstm", "algo.minibatches=2"]).algo,
            compose_config(["network=lstm"]).network,
            (4,),
            Categorical(2),
            torch.device("cpu"),
        )


def test_reinforce_return_horizon_learns_steps_of_open_episodes_once_their_horizon_is_known():
    cfg = compose_config(["algo=reinforce", "network=mlp", "algo.return_horizon=3"])
    algo = build_agent(Reinforce, cfg.algo, cfg.network, (4,), Categorical(2), torch.device("cpu"), fast=cfg.fast)
    # no episode ends: of 5 steps per env, steps 0-1 have 3 successors known (learned), 2-4 wait
    first = algo.update(_batch(algo, [[], []], 5))
    assert first["learned_steps"] == 2 * 2 and algo.carry.shape == (2, 3)
    assert not algo.carry_learned.any()
    # 2 more steps: carried steps 2-3 (now 0-1 of the carry) become learnable, 3 steps wait again
    second = algo.update(_batch(algo, [[], []], 2))
    assert second["learned_steps"] == 2 * 2 and algo.carry.shape == (2, 3)


def test_reinforce_entropy_bonus_keeps_the_policy_stochastic():
    """With algo.entropy_coeff the same updates leave the policy's entropy higher than without."""
    entropies = {}
    for coeff in (0.0, 1.0):
        torch.manual_seed(0)
        cfg = compose_config(
            ["algo=reinforce", "network=mlp", "algo.return_horizon=1", f"algo.entropy_coeff={coeff}", "algo.lr=1e-2"]
        )
        algo = build_agent(Reinforce, cfg.algo, cfg.network, (4,), Categorical(2), torch.device("cpu"), fast=cfg.fast)
        torch.manual_seed(1)
        batches = [_batch(algo, [[], []], 8) for _ in range(10)]
        for batch in batches:
            batch["next", "reward"] = (
                batch["action"].unsqueeze(-1).float()
            )  # action 1 pays: the policy grows sure of it
            logs = algo.update(batch)
        assert ("entropy" in logs) == (coeff > 0)
        with torch.no_grad():
            entropies[coeff] = algo.actor.get_dist(batches[-1]).entropy().mean().item()
    assert entropies[1.0] > entropies[0.0] + 0.05, entropies


def test_reinforce_entropy_weight_anneals_linearly_per_frame_and_resumes():
    cfg = compose_config(
        [
            "algo=reinforce",
            "network=mlp",
            "algo.return_horizon=1",
            "algo.entropy_coeff=0.02",
            "algo.entropy_coeff_final=0.004",
            "algo.entropy_anneal_start=16",
            "algo.entropy_anneal_frames=32",
        ]
    )
    algo = build_agent(Reinforce, cfg.algo, cfg.network, (4,), Categorical(2), torch.device("cpu"), fast=cfg.fast)
    weights = [algo.update(_batch(algo, [[], []], 8))["entropy_coeff"] for _ in range(5)]  # 16 frames each
    torch.testing.assert_close(weights, [0.02, 0.02, 0.012, 0.004, 0.004])  # the weight each batch was learned with
    resumed = build_agent(Reinforce, cfg.algo, cfg.network, (4,), Categorical(2), torch.device("cpu"), fast=cfg.fast)
    resumed.load_extra_state(algo.extra_state())
    assert resumed.entropy_weight() == pytest.approx(0.004)
    with pytest.raises(UserError, match="entropy_anneal_frames"):
        validate(compose_config(["algo=reinforce", "algo.entropy_anneal_frames=-1"]))


def test_policy_entropy_of_a_tanh_normal_policy_is_a_sample_estimate():
    """TanhNormal has no closed-form entropy: policy_entropy falls back to -log pi(a|s), a ~ pi."""
    from torchrl.modules import TanhNormal

    from unified.algorithms.reinforce import policy_entropy

    torch.manual_seed(0)
    narrow, wide = (TanhNormal(torch.zeros(4096, 2), torch.full((4096, 2), scale)) for scale in (0.05, 0.5))
    assert policy_entropy(narrow).shape == (4096,)
    assert policy_entropy(wide).mean() > policy_entropy(narrow).mean() + 1.0  # a wider policy: more entropy
    assert torch.isfinite(policy_entropy(wide)).all()


def test_lstm_policy_rerun_from_a_stored_state_reproduces_the_rollout():
    """REINFORCE+LSTM learns a span of a batch from the recurrent state stored at the span's first
    step (with algo.bptt_steps, at each chunk's): re-run in recurrent mode from there (episode
    restarts inside included), the actor gives the very outputs it gave while acting."""
    from torchrl.modules import set_recurrent_mode

    from unified.algorithms import ALGORITHMS
    from unified.envs import make_env
    from unified.envs.base import with_policy_transforms

    cfg = compose_config(["algo=reinforce", "network=lstm", "env=cartpole"])
    env = make_env(cfg.env, 2, torch.device("cpu"), 0)
    agent = build_agent(
        ALGORITHMS["reinforce"].target,
        cfg.algo,
        cfg.network,
        (4,),
        env.action_spec_unbatched,
        torch.device("cpu"),
        fast=cfg.fast,
    )
    env = with_policy_transforms(env, agent.collect_policy)
    with torch.no_grad():
        rollout = env.rollout(60, agent.collect_policy, break_when_any_done=False)
    assert rollout["next", "done"].any()  # CartPole's random-ish policy ends episodes within 60 steps
    for first, chunk in ((0, 0), (17, 0), (5, 7)):
        span = rollout[:, first:].exclude("logits")
        if chunk:  # algo.bptt_steps: the span cut into chunks, each from its own stored state
            span["is_init"] = span["is_init"].clone()
            span["is_init"][:, ::chunk] = True
        with torch.no_grad(), set_recurrent_mode(True):
            rerun = agent.actor(span)
        torch.testing.assert_close(rerun["logits"], rollout[:, first:]["logits"])


def test_a2c_replay_refuses_an_lstm(tmp_path):
    with pytest.raises(UserError, match="network=mlp"):
        run_config(["algo=a2c", "algo.replay=true", "network=lstm", "env=cartpole", *TINY], tmp_path / "run")


@pytest.mark.parametrize(
    "network, env",
    [("mlp", ["env=cartpole"]), ("cnn", ["env=catch"]), ("mlp", ["env=gym", "env.id=Pendulum-v1", "env.num_envs=4"])],
    ids=["discrete-mlp", "discrete-cnn", "continuous-mlp"],
)
def test_a2c_replay_tiny_run(tmp_path, network, env):
    summary = run_config(
        ["algo=a2c", "algo.replay=true", "algo.learning_starts=64", f"network={network}", *env, *TINY], tmp_path / "run"
    )
    assert summary["frames"] >= 512
    updates = (tmp_path / "run" / "updates.csv").read_text()
    assert "loss_objective" in updates.splitlines()[0]  # it did learn from its own buffer


@pytest.mark.parametrize("algo", ["reinforce", "a2c"])
def test_checkpoint_resume_continues_the_run(tmp_path, algo):
    overrides = [f"algo={algo}", "env=cartpole", *TINY]
    run_config(overrides, tmp_path / "run")
    summary = run_config([*overrides[: -len(TINY)], *TINY[1:], "train.frames=1024", "resume=true"], tmp_path / "run")
    assert summary["frames"] >= 1024


@pytest.mark.learning
@pytest.mark.parametrize("experiment, frames", [("cartpole_reinforce", 60_000), ("cartpole_a2c", 50_000)])
def test_reaches_475_on_cartpole_v1(tmp_path, experiment, frames):
    """Budgets ~2x the frames seeds 0-2 needed while tuning (REINFORCE 20-27k, A2C 8-20k)."""
    summary = run_config(
        [f"experiment={experiment}", f"train.frames={frames}", "eval.every=2048", *STOP_AT_475], tmp_path / "run"
    )
    assert summary["eval"]["max_episode_return"] >= 475, summary["eval"]
    assert summary["target_return"]["eval"] is not None and summary["frames"] < frames  # stopped by the target


@pytest.mark.parametrize("shared", [False, True])
def test_categorical_sampler_acts_as_the_probabilistic_actor(shared):
    """unified.fast's collection policy (the CategoricalSampler) acts as the stock one (the
    ProbabilisticActor itself), on a network of its own or a shared trunk: the same actions for the
    same seed, the same log-probs, and the greedy action under ExplorationType.DETERMINISTIC."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    from unified.fast.acting import CategoricalSampler, categorical_policy
    from unified.networks.heads import make_actor, make_shared_actor_critic

    cfg = compose_config(["algo=ppo"])
    spec = Categorical(3)
    if shared:
        actor = make_shared_actor_critic(cfg.network, (4,), spec, torch.device("cpu"))[0]
    else:
        actor = make_actor(cfg.network, (4,), spec)
    sampler, stock = categorical_policy(actor), actor
    assert isinstance(sampler.module, CategoricalSampler)
    obs = TensorDict({"observation": torch.randn(64, 4)}, batch_size=[64])
    with torch.no_grad():
        for mode in (ExplorationType.RANDOM, ExplorationType.DETERMINISTIC):
            with set_exploration_type(mode):
                torch.manual_seed(0)
                ours = sampler(obs.clone())
                torch.manual_seed(0)
                theirs = stock(obs.clone())
            assert torch.equal(ours["action"], theirs["action"]), mode
            torch.testing.assert_close(ours["action_log_prob"], theirs["action_log_prob"])
            torch.testing.assert_close(ours["logits"], theirs["logits"])
        assert not torch.equal(ours["action"], torch.zeros_like(ours["action"]))  # the check above saw varied actions


@pytest.mark.parametrize("action", ["discrete", "continuous"])
def test_ppo_shared_network_loss_reads_the_actor_pass_trunk(action):
    """algo.shared_network: the critic's head reads the trunk output the actor's pass wrote. Its
    losses and every gradient must equal ClipPPOLoss's with a critic that re-runs the trunk itself
    (no stale, gradient-free trunk read), and the critic's loss must reach the trunk."""
    from torchrl.data import Bounded
    from torchrl.objectives import ClipPPOLoss

    from unified.algorithms.ppo import PPO

    spec = Categorical(3) if action == "discrete" else Bounded(-1.0, 1.0, shape=(2,))
    cfg = compose_config(["algo=ppo", "algo.shared_network=true", "algo.entropy_coeff=0.01"])
    torch.manual_seed(0)
    agent = build_agent(PPO, cfg.algo, cfg.network, (4,), spec, torch.device("cpu"), fast=cfg.fast)
    td = TensorDict({"observation": torch.randn(32, 4)}, batch_size=[32])
    with torch.no_grad():
        agent.actor(td)
    td.set("advantage", torch.randn(32, 1))
    td.set("value_target", torch.randn(32, 1))
    td.exclude("trunk", inplace=True)  # as in a collected batch: the sampler never writes it
    reference = ClipPPOLoss(
        agent.actor,
        agent.critic,
        clip_epsilon=cfg.algo.clip_epsilon,
        entropy_coeff=0.01,
        critic_coeff=cfg.algo.critic_coeff,
        loss_critic_type="l2",
        functional=False,
        normalize_advantage=cfg.algo.normalize_advantage,
    )
    trunk = list(agent.critic.trunk.parameters())
    grads = []
    for loss in (agent.loss, reference):
        torch.manual_seed(1)  # the same draws for TanhNormal's sampled entropy
        out = loss(td.clone())
        total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
        params = list(agent.actor.parameters()) + list(agent.critic.head.parameters())
        grads.append((out.select("loss_objective", "loss_critic", "loss_entropy"), torch.autograd.grad(total, params)))
    torch.testing.assert_close(grads[0][0], grads[1][0])
    for ours, theirs in zip(grads[0][1], grads[1][1]):
        torch.testing.assert_close(ours, theirs)
    critic_grad = torch.autograd.grad(agent.loss(td.clone())["loss_critic"], trunk)
    assert all(g.abs().sum() > 0 for g in critic_grad)  # the value loss trains the shared trunk too
    assert sum(p.numel() for p in agent.loss.parameters()) == sum(p.numel() for p in params)  # each once


@pytest.mark.parametrize("algo", ["ppo", "reinforce"])
def test_shared_network_tiny_runs_and_refusals(tmp_path, algo):
    for name, overrides in [
        ("cnn", ["network=cnn", "network.encoder=nips", "env=catch"]),
        ("lstm", ["network=lstm", "network.hidden=[]", "env=cartpole"]),
        ("lstm_hidden", ["network=lstm", "network.hidden=[16]", "env=cartpole"]),
    ]:
        summary = run_config([f"algo={algo}", "algo.shared_network=true", *overrides, *TINY], tmp_path / name)
        assert summary["frames"] >= 512, name
    with pytest.raises(UserError, match="hidden layer"):
        run_config(
            [f"algo={algo}", "algo.shared_network=true", "network.hidden=[]", "env=cartpole", *TINY], tmp_path / "flat"
        )
    if algo == "reinforce":
        with pytest.raises(UserError, match="baseline=true"):
            run_config(
                ["algo=reinforce", "algo.shared_network=true", "algo.baseline=false", "env=cartpole", *TINY],
                tmp_path / "plain",
            )


@pytest.mark.parametrize("network", ["mlp", "lstm"])
def test_reinforce_shared_network_loss_reads_the_actor_pass_trunk(network):
    """As the PPO test: the baseline head on the policy's trunk gets the same losses and gradients
    as ReinforceLoss with a critic that re-runs the trunk, on sequences for an LSTM."""
    from torchrl.modules import set_recurrent_mode
    from torchrl.objectives import ReinforceLoss

    cfg = compose_config(["algo=reinforce", "algo.shared_network=true", f"network={network}", "network.hidden=[16]"])
    torch.manual_seed(0)
    agent = build_agent(Reinforce, cfg.algo, cfg.network, (4,), Categorical(2), torch.device("cpu"), fast=cfg.fast)
    envs, steps = 3, 5
    td = TensorDict({"observation": torch.randn(envs, steps, 4)}, batch_size=[envs, steps])
    if network == "lstm":
        is_init = torch.zeros(envs, steps, 1, dtype=torch.bool)
        is_init[:, 0] = True
        td.update(
            {
                "is_init": is_init,
                "trunk_h": torch.randn(envs, steps, 1, 128) * 0.1,
                "trunk_c": torch.randn(envs, steps, 1, 128) * 0.1,
            }
        )
    with torch.no_grad(), set_recurrent_mode(network == "lstm"):
        agent.actor(td)
    td.set("advantage", torch.randn(envs, steps, 1))
    td.set("value_target", torch.randn(envs, steps, 1))
    td.exclude("trunk", inplace=True)
    reference = ReinforceLoss(agent.actor, agent.critic, loss_critic_type="l2", reduction="none")
    params = agent.learned
    results = []
    for loss in (agent.loss, reference):
        with set_recurrent_mode(network == "lstm"):
            out = loss(td.clone())
        total = out["loss_actor"].mean() + out["loss_value"].mean()
        results.append((out["loss_actor"], out["loss_value"], torch.autograd.grad(total, params)))
    torch.testing.assert_close(results[0][0], results[1][0])
    torch.testing.assert_close(results[0][1], results[1][1])
    for ours, theirs in zip(results[0][2], results[1][2]):
        torch.testing.assert_close(ours, theirs)
    with set_recurrent_mode(network == "lstm"):
        value_grad = torch.autograd.grad(
            agent.loss(td.clone())["loss_value"].mean(), list(agent.critic.trunk.parameters()), allow_unused=True
        )
    assert sum(float(g.abs().sum()) for g in value_grad if g is not None) > 0  # the value loss trains the trunk
