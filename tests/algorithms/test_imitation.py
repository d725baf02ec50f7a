"""Imitation learning: record a trained agent into a dataset, its statistics, and BC / DAgger /
GAIL learning from it; bad datasets are user mistakes (one line, exit 2).

One PPO expert (experiment=cartpole_ppo, stopped at an evaluation return of 475) and one
recorded dataset are shared by the whole module.
"""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical

from unified.common.errors import UserError
from unified.datasets import DatasetWriter, describe_action_spec, describe_observation, load_dataset, statistics

from conftest import TINY, UNIFIED_RUN, build_agent, compose_config, run_config

# its evaluations: 2 envs side by side for 500 steps (2 whole episodes when the pole stays up), not 1 env for 1000
# steps (twice the policy calls); the expert stops at the same frames (14336), its training rows (losses) the same
EXPERT = [
    "experiment=cartpole_ppo",
    "train.stop_at_target=eval",
    "train.frames=30000",
    "eval.every=2048",
    "eval.steps=500",
    "env.eval_num_envs=2",
    "checkpoint.every=1000000",
    "progress=none",
    "seed=0",
]
RECORD_FRAMES = 8000  # 8 envs x 1000 steps: ~16 complete CartPole-v1 episodes
IL_ENV = ["env=cartpole", "env.num_envs=8", "metrics.target_return=475", "progress=none"]


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    root = tmp_path_factory.mktemp("imitation")
    expert = run_config(EXPERT, root / "expert")
    assert expert["eval"]["max_episode_return"] >= 475, expert["eval"]
    record = [
        "experiment=cartpole_ppo",
        "env.num_envs=8",
        "mode=record",
        f"checkpoint.load={root / 'expert'}",
        f"record.frames={RECORD_FRAMES}",
        "progress=none",
    ]
    recorded = run_config(record, root / "record")
    return SimpleNamespace(
        root=root,
        expert=root / "expert",
        run=root / "record",
        dataset=Path(recorded["dataset"]),
        summary=recorded,
        record=record,
    )


# ---------------------------------------------------------------------------- record / load
def test_a_dataset_round_trips_exactly(tmp_path):
    """Written chunk by chunk (uint8 images, floats, dones), read back bit for bit, stream-major."""
    n, t = 3, 7
    g = torch.Generator().manual_seed(0)
    obs = torch.randint(0, 256, (n, t + 1, 2, 5, 5), dtype=torch.uint8, generator=g)
    done = torch.zeros(n, t, 1, dtype=torch.bool)
    done[0, 2] = done[0, 6] = done[2, 4] = True
    full = TensorDict(
        {
            "observation": obs[:, :-1],
            "action": torch.randint(0, 3, (n, t), generator=g),
            "next": {
                "observation": obs[:, 1:],
                "reward": torch.randn(n, t, 1, generator=g),
                "done": done,
                "terminated": done.clone(),
            },
        },
        batch_size=[n, t],
    )
    info = {
        "env": "test",
        "demonstrator": "hand",
        "observation": describe_observation((2, 5, 5), torch.uint8),
        "action": describe_action_spec(Categorical(3)),
    }
    writer = DatasetWriter(tmp_path, n, t, full[:, :4], info)
    writer.write(full[:, :4])
    writer.write(full[:, 4:])
    path, stats = writer.finish(window=3)
    assert not list(tmp_path.glob(".dataset.tmp*"))  # the temporary folder was renamed into place
    data = load_dataset(path).data
    flat = full.reshape(-1)  # stream-major: env 0's 7 steps, then env 1's, then env 2's
    for key in [
        "observation",
        "action",
        ("next", "observation"),
        ("next", "reward"),
        ("next", "done"),
        ("next", "terminated"),
    ]:
        assert data[key].dtype == flat[key].dtype and torch.equal(torch.as_tensor(data[key]), flat[key]), key
    assert torch.equal(
        torch.as_tensor(data["next", "truncated"]), torch.zeros(n * t, 1, dtype=torch.bool)
    )  # filled in: done & ~terminated
    # episodes: env 0 ends two (steps 0-2, 3-6); env 1 none (one open episode); env 2 one (0-4), then an open one
    assert data["episode"].tolist() == [0, 0, 0, 1, 1, 1, 1] + [2] * 7 + [3] * 5 + [4] * 2
    assert stats["episodes"]["count"] == 3 and stats["incomplete_episodes"] == 2
    with pytest.raises(UserError, match="never overwritten"):
        DatasetWriter(tmp_path, n, t, full, info)


def test_recording_holds_the_experts_greedy_rollout(demo):
    data = load_dataset(demo.dataset).data
    info = json.loads((demo.dataset / "dataset.json").read_text())
    assert len(data) == info["frames"] == RECORD_FRAMES and info["num_envs"] == 8 and info["demonstrator"] == "ppo"
    assert info["observation"] == {"shape": [4], "dtype": "float32"} and info["action"]["n"] == 2
    # consecutive rows of one stream continue each other, except across an episode's end
    obs, nxt = data["observation"].reshape(8, -1, 4), data["next", "observation"].reshape(8, -1, 4)
    done = data["next", "done"].reshape(8, -1)
    same = (obs[:, 1:] == nxt[:, :-1]).all(-1)
    assert same[~done[:, :-1]].all() and not same[done[:, :-1]].any()
    # the actions are the expert's greedy ones on the recorded states
    from unified.loop.experiment import Experiment

    cfg = compose_config(["experiment=cartpole_ppo"])
    expert = Experiment(cfg, demo.root / "unused")
    expert.load_weights(str(demo.expert), full=False)
    with torch.no_grad():
        logits = expert.algo.actor.params_net(
            TensorDict({"observation": torch.as_tensor(data["observation"])}, [len(data)])
        )["logits"]
    assert torch.equal(logits.argmax(-1), torch.as_tensor(data["action"]))


def test_recording_again_gives_the_same_dataset_and_never_overwrites(demo, tmp_path):
    again = run_config(demo.record, tmp_path / "again")
    a, b = load_dataset(demo.dataset).data, load_dataset(again["dataset"]).data
    assert (a == b).all()
    with pytest.raises(UserError, match="already holds a run"):
        run_config(demo.record, demo.run)
    with pytest.raises(UserError, match="mode=record needs a trained policy"):
        run_config(["env=cartpole", "mode=record"], tmp_path / "none")


# ---------------------------------------------------------------------------- statistics
def test_statistics_match_a_hand_computation():
    rewards = np.array([[1, 2, 3, 4, 5, 6], [10, 0, 0, 1, 1, 1]], dtype=float)
    dones = np.array([[0, 1, 0, 0, 1, 0], [0, 0, 1, 0, 0, 0]], dtype=bool)
    s = statistics(rewards, dones, window=3)
    # complete episodes: env 0: 1+2=3, 3+4+5=12 (6 is open); env 1: 10+0+0=10 (1+1+1 is open)
    returns = np.array([3.0, 12.0, 10.0])
    assert s["interactions"] == 12 and s["incomplete_episodes"] == 2
    assert s["episodes"] == {
        "count": 3,
        "average_reward": pytest.approx(25 / 3),
        "std_dev": pytest.approx(np.sqrt(((returns - 25 / 3) ** 2).mean())),
        "max_reward": 12.0,
        "min_reward": 3.0,
    }
    # 3-step windows per stream: 6, 15, 10, 3
    assert s["windows"] == {
        "window": 3,
        "count": 4,
        "average_reward": 8.5,
        "std_dev": pytest.approx(np.std([6, 15, 10, 3])),
        "max_reward": 15.0,
        "min_reward": 3.0,
    }


def test_recorded_statistics_are_the_datasets_and_are_saved_beside_it(demo):
    data = load_dataset(demo.dataset).data
    rewards = torch.as_tensor(data["next", "reward"]).reshape(8, -1).double().numpy()
    dones = torch.as_tensor(data["next", "done"]).reshape(8, -1).numpy()
    saved = json.loads((demo.dataset / "stats.json").read_text())
    assert saved == statistics(rewards, dones, window=1000) == demo.summary["statistics"]
    # by hand, from the episode ids: the returns of the episodes whose last row is done
    episode, reward, done = (
        torch.as_tensor(data[k]).reshape(-1).numpy() for k in ("episode", ("next", "reward"), ("next", "done"))
    )
    returns = [reward[episode == e].sum() for e in np.unique(episode) if done[episode == e][-1]]
    assert saved["episodes"]["count"] == len(returns) >= 10 and saved["interactions"] == RECORD_FRAMES
    assert saved["episodes"]["average_reward"] == pytest.approx(np.mean(returns)) and saved["episodes"][
        "std_dev"
    ] == pytest.approx(np.std(returns))
    assert (saved["episodes"]["max_reward"], saved["episodes"]["min_reward"]) == (max(returns), min(returns))
    assert saved["windows"]["count"] == 8 and saved["windows"]["average_reward"] == 1000.0  # CartPole-v1: +1 per step
    table = (demo.dataset / "stats.md").read_text()
    assert "| ppo | cartpole | episode | 8000 |" in table and demo.summary["table"] in table


# ---------------------------------------------------------------------------- BC
@pytest.mark.learning
def test_bc_learns_cartpole_from_the_recorded_dataset(demo, tmp_path):
    summary = run_config(
        [
            *IL_ENV,
            "algo=bc",
            f"algo.dataset={demo.dataset}",
            "train.stop_at_target=eval",
            "train.frames=20000",
            "eval.every=1024",
            "checkpoint.every=1000000",
            "seed=0",
        ],
        tmp_path / "bc",
    )
    assert summary["eval"]["max_episode_return"] >= 475, summary["eval"]
    assert summary["frames"] < 20000  # stopped by the target
    demos = summary["demonstrations"]
    assert demos["average_episode_reward"] == demo.summary["statistics"]["episodes"]["average_reward"]
    assert demos["max_eval_episode_return_share"] == pytest.approx(
        summary["eval"]["max_episode_return"] / demos["average_episode_reward"]
    )
    with open(tmp_path / "bc" / "updates.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["loss_bc"] and any(r["return_vs_demonstrations"] for r in rows)
    ratios = [
        (float(r["episode_return"]), float(r["return_vs_demonstrations"]))
        for r in rows
        if r["return_vs_demonstrations"]
    ]
    assert all(v / demos["average_episode_reward"] == pytest.approx(q) for v, q in ratios)


def test_bc_continuous_losses_are_finite_at_the_action_bounds():
    from unified.algorithms.imitation import make_bc_loss
    from unified.networks.heads import make_actor

    spec = Bounded(-2 * torch.ones(1), 2 * torch.ones(1), (1,))
    actor = make_actor(compose_config(["network=mlp"]).network, (3,), spec)
    td = TensorDict({"observation": torch.randn(8, 3), "action": torch.tensor([[-2.0], [2.0]] * 4)}, [8])
    for kind in ("nll", "mse"):
        loss = make_bc_loss(actor, spec, kind)(td)
        loss.backward()
        assert torch.isfinite(loss) and all(torch.isfinite(p.grad).all() for p in actor.parameters())


# ---------------------------------------------------------------------------- DAgger
def test_dagger_beta_schedules():
    from unified.algorithms.dagger import next_beta

    def run(schedule, n=4):
        beta, out = 1.0, []
        for updates in range(1, n + 1):
            beta = next_beta(beta, updates, 0.5, schedule)
            out.append(beta)
        return out

    assert run("geometric") == [0.5, 0.25, 0.125, 0.0625]  # 0.5 ** n
    assert run("literal") == [0.5, 0.25, 0.25**3, 0.25**12]  # Algorithm 6 as printed: beta <- beta ** n


def _dagger(demo, *overrides):
    from unified.algorithms.dagger import DAgger

    cfg = compose_config(
        [
            "env=cartpole",
            "algo=dagger",
            f"algo.dataset={demo.dataset}",
            "algo.aggregate_every=64",
            "algo.expert_epochs=1",
            "algo.epochs=0.05",
            "algo.batch_size=64",
            *overrides,
        ]
    )
    return build_agent(DAgger, cfg.algo, cfg.network, (4,), Categorical(2), torch.device("cpu"), fast=cfg.fast)


def _batch(seed: int, n: int = 4, t: int = 8) -> TensorDict:
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        {
            "observation": torch.randn(n, t, 4, generator=g),
            "action": torch.randint(0, 2, (n, t), generator=g),
            "expert_action": torch.randint(0, 2, (n, t), generator=g),
        },
        [n, t],
    )


@pytest.mark.parametrize("labels", ["expert", "executed"])
def test_dagger_aggregates_and_updates_beta_step_by_step(demo, labels):
    algo = _dagger(demo, f"algo.labels={labels}")
    size = len(load_dataset(demo.dataset))
    assert (algo.beta, len(algo.sampler), algo.collect_policy.beta) == (1.0, size, 1.0)
    seen, betas = [], []
    for step in range(6):  # 32 frames per batch, aggregation every 64: after batches 2, 4 and 6
        batch = _batch(step)
        logs = algo.update(batch)
        seen.append(batch)
        if step == 0:  # the supervised stage ran first: the learner starts as a copy of the expert network
            assert "loss_expert" in logs
            assert all(torch.equal(a, b) for a, b in zip(algo.learner.parameters(), algo.expert_net.parameters()))
        aggregations = (step + 1) // 2
        assert algo.updates == aggregations and len(algo.sampler) == size + 64 * aggregations
        assert algo.buffered == 32 * ((step + 1) % 2)
        assert ("loss_bc" in logs) == (step % 2 == 1)
        betas.append(algo.beta)
    assert betas == [1.0, 0.5, 0.5, 0.25, 0.25, 0.125] and algo.collect_policy.beta == 0.125
    obs, act = algo.sampler.aggregated()
    key = "expert_action" if labels == "expert" else "action"
    assert torch.equal(obs, torch.cat([b["observation"].reshape(-1, 4) for b in seen]))
    assert torch.equal(act, torch.cat([b[key].reshape(-1) for b in seen]))
    # a checkpoint's state brings the schedule and the aggregate back
    again = _dagger(demo, f"algo.labels={labels}")
    again.load_state_dict(algo.state_dict())
    assert again.beta == 0.125 and again.updates == 3 and torch.equal(again.sampler.aggregated()[0], obs)


def test_dagger_mixture_acts_with_the_expert_with_probability_beta(demo):
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    algo = _dagger(demo)
    algo.update(_batch(0))  # trains the expert network; learner = copy
    for net, action in ((algo.expert_net, 0), (algo.learner, 1)):  # the expert now always picks 0, the learner 1
        last = net.network.module[0][-1]  # the MLP's output layer
        torch.nn.init.zeros_(last.weight)
        torch.nn.init.zeros_(last.bias)
        last.bias.data[action] = 1.0
    td = TensorDict({"observation": torch.randn(4000, 4)}, [4000])
    policy = algo.collect_policy
    for beta in (1.0, 0.0, 0.3):
        policy.beta = beta
        out = policy(td.clone())
        assert (out["expert_action"] == 0).all()
        assert abs(float((out["action"] == 0).float().mean()) - beta) < 0.03
    with set_exploration_type(ExplorationType.DETERMINISTIC):  # evaluation: the learner alone
        policy.beta = 1.0
        assert (policy(td.clone())["action"] == 1).all()


def test_dagger_with_a_checkpoint_expert_labels_the_learners_states(demo, tmp_path):
    summary = run_config(
        [
            *IL_ENV,
            "algo=dagger",
            f"algo.expert={demo.expert}",
            "algo.aggregate_every=256",
            "algo.epochs=1",
            "algo.batch_size=64",
            *TINY,
        ],
        tmp_path / "dagger",
    )
    assert summary["algo"] == "dagger" and summary["frames"] >= 512 and "demonstrations" not in summary
    with open(tmp_path / "dagger" / "updates.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["beta"]) for r in rows] == [0.5, 0.25]  # 256 frames per batch: an update after each
    assert float(rows[-1]["aggregate_size"]) == summary["frames"]  # no dataset: the aggregate is all labelled states
    with pytest.raises(UserError, match="algo.expert=.*no such file"):
        run_config([*IL_ENV, "algo=dagger", f"algo.expert={tmp_path / 'nowhere'}", *TINY], tmp_path / "bad")


# ---------------------------------------------------------------------------- GAIL
def _gail(demo, *overrides):
    from unified.algorithms.gail import GAIL

    cfg = compose_config(["env=cartpole", "algo=gail", f"algo.dataset={demo.dataset}", *overrides])
    return build_agent(GAIL, cfg.algo, cfg.network, (4,), Categorical(2), torch.device("cpu"), fast=cfg.fast)


def test_gail_discriminator_separates_demonstrations_from_random_pairs_and_rewards_minus_log_1_minus_d(demo):
    torch.manual_seed(0)
    gail = _gail(demo, "algo.disc_lr=3e-3")
    data = load_dataset(demo.dataset).data
    expert_obs, expert_act = torch.as_tensor(data["observation"]), torch.as_tensor(data["action"])
    scale = expert_obs.std(0)

    def random_pairs(n=512):
        return torch.randn(n, 4) * 3 * scale, torch.randint(0, 2, (n,))

    for _ in range(100):
        gail.discriminator_step(*random_pairs())
    with torch.no_grad():
        d_expert = gail.probability(expert_obs, expert_act).squeeze(-1)
        obs, act = random_pairs(4000)
        d_random = gail.probability(obs, act).squeeze(-1)
        accuracy = ((d_expert > 0.5).float().mean() + (d_random < 0.5).float().mean()) / 2
        assert accuracy > 0.9 and d_expert.mean() > d_random.mean() + 0.5, (
            float(accuracy),
            float(d_expert.mean()),
            float(d_random.mean()),
        )
        for o, a in ((expert_obs, expert_act), (obs, act)):
            assert torch.allclose(gail.reward(o, a), -torch.log(1 - gail.probability(o, a)), rtol=1e-4, atol=1e-5)


def test_gail_learns_on_its_reward_but_the_run_logs_the_envs(demo, tmp_path):
    run_config([*IL_ENV, "algo=gail", f"algo.dataset={demo.dataset}", "algo.bc_epochs=1", *TINY], tmp_path / "gail")
    with open(tmp_path / "gail" / "updates.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["loss_bc"] and not any(r["loss_bc"] for r in rows[1:])  # the warm start, once
    assert all(0 < float(r["gail_reward"]) for r in rows)
    with open(tmp_path / "gail" / "metrics.csv") as fh:
        windows = [float(r["reward"]) for r in csv.DictReader(fh)]
    assert windows and all(
        w == 16.0 for w in windows
    )  # CartPole pays +1 per step: 16 per 16-step window, not D's reward
    no_bc = _gail(demo, "algo.bc_warmstart=false")
    logs = no_bc.update(
        TensorDict(
            {
                "observation": torch.randn(2, 8, 4),
                "action": torch.randint(0, 2, (2, 8)),
                "action_log_prob": torch.full((2, 8), -0.69),
                "next": {
                    "observation": torch.randn(2, 8, 4),
                    "reward": torch.ones(2, 8, 1),
                    "done": torch.zeros(2, 8, 1, dtype=torch.bool),
                    "terminated": torch.zeros(2, 8, 1, dtype=torch.bool),
                },
            },
            [2, 8],
        )
    )
    assert "loss_bc" not in logs and "loss_discriminator" in logs  # the thesis's "GAIL w/o BC"


@pytest.mark.parametrize("algo", ["gail", "dagger"])
def test_the_supervised_stage_runs_before_the_first_interaction_on_the_training_clock(
    demo, tmp_path, monkeypatch, algo
):
    """Algorithms 6 and 7 train (the expert network; the initial policy) before their loops: the
    first batch, and so the first window, must be collected by the trained policy, not by the
    untrained one (which dropped the ball in BallBalance's first window), and the supervised
    stage's time counts as training time."""
    import time

    import unified.algorithms.dagger as dagger
    import unified.algorithms.gail as gail
    from unified.fast.acting import CategoricalSampler
    from unified.networks.heads import Actor

    events, spent = [], []

    def timed(module, name):
        original = getattr(module, name)

        def wrapper(*args, **kwargs):
            events.append("learn")
            t0 = time.perf_counter()
            out = original(*args, **kwargs)
            spent.append(time.perf_counter() - t0)
            return out

        monkeypatch.setattr(module, name, wrapper)

    def acting(cls):
        original = cls.forward

        def forward(self, *args, **kwargs):
            events.append("act")
            return original(self, *args, **kwargs)

        monkeypatch.setattr(cls, "forward", forward)

    if algo == "gail":
        timed(gail, "bc_steps")  # the warm start's gradient steps
        # PPO's acting module on CartPole: the fast sampler, or with fast=false the actor itself
        acting(CategoricalSampler if compose_config(IL_ENV).fast else Actor)
        extra = ["algo.bc_epochs=1"]
    else:
        timed(dagger, "bc_steps")  # the expert network's training (then the learner's at each aggregation)
        acting(dagger.MixturePolicy)
        extra = ["algo.expert_epochs=1", "algo.aggregate_every=1000000"]
    run_config([*IL_ENV, f"algo={algo}", f"algo.dataset={demo.dataset}", *extra, *TINY], tmp_path / algo)
    assert events[0] == "learn" and "act" in events, events[:5]
    with open(tmp_path / algo / "updates.csv") as fh:
        rows = list(csv.DictReader(fh))
    key = "loss_bc" if algo == "gail" else "loss_expert"
    assert rows[0][key] and not any(r[key] for r in rows[1:])  # logged once, with the first batch
    assert float(rows[0]["seconds"]) >= spent[0]  # on the training clock


# ---------------------------------------------------------------------------- bad datasets
def test_bad_datasets_are_one_line_and_exit_2(demo, tmp_path):
    truncated = tmp_path / "truncated"
    shutil.copytree(demo.dataset, truncated)
    with open(truncated / "data" / "observation.memmap", "r+b") as fh:
        fh.truncate(1000)
    cases = {
        "missing": ([f"algo.dataset={tmp_path / 'nowhere'}"], "no such file or folder"),
        "truncated": ([f"algo.dataset={truncated}"], "truncated"),
        "shapes": (
            [f"algo.dataset={demo.dataset}", "env.frame_stack=2"],
            "observations are float32[4], this env's are float32[8]",
        ),
    }
    procs = {
        name: subprocess.Popen(
            [UNIFIED_RUN, "env=cartpole", "algo=bc", *args, "train.frames=64", "progress=none"],
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name, (args, _) in cases.items()
    }  # in parallel: each pays the interpreter's start-up
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=240)
        lines = err.strip().splitlines()
        assert proc.returncode == 2, (name, err)
        assert len(lines) == 1 and lines[0].startswith("unified-run: error: algo.dataset="), (name, err)
        assert cases[name][1] in lines[0] and "Traceback" not in err, (name, lines[0])
    assert not list(tmp_path.rglob("config.yaml"))  # no run folder was started


def test_a_dataset_with_other_actions_is_refused(demo):
    demos = load_dataset(demo.dataset)
    with pytest.raises(UserError, match="its actions are discrete with 2 choices"):
        demos.check((4,), Bounded(-torch.ones(1), torch.ones(1), (1,)))
    with pytest.raises(UserError, match="its actions are discrete with 2 choices"):
        demos.check((4,), Categorical(3))
    with pytest.raises(UserError, match="learns from demonstrations: pass algo.dataset"):
        _gail(SimpleNamespace(dataset=""))


# ---------------------------------------------------------------------------- Minari (optional package)
def test_a_gymnasium_dataset_exports_to_minari_and_reads_back(tmp_path, monkeypatch):
    minari = pytest.importorskip("minari")
    from unified.datasets import export_minari

    gym = ["env=gym", "env.id=CartPole-v1", "env.num_envs=4", "algo=ppo"]
    run_config([*gym, *TINY], tmp_path / "expert")
    run_config(
        [*gym, "mode=record", f"checkpoint.load={tmp_path / 'expert'}", "record.frames=400", "progress=none"],
        tmp_path / "record",
    )
    export_minari(tmp_path / "record", "cartpole/unified-test-v0", out_dir=tmp_path / "minari")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    episodes = list(minari.load_dataset("cartpole/unified-test-v0", download=False).iterate_episodes())
    data = load_dataset(tmp_path / "record").data
    assert sum(len(e.actions) for e in episodes) == len(data) == 400
    first = len(episodes[0].actions)
    assert np.array_equal(episodes[0].observations[:-1], torch.as_tensor(data["observation"][:first]).numpy())
    assert np.array_equal(episodes[0].observations[-1], torch.as_tensor(data["next", "observation"][first - 1]).numpy())
    assert np.array_equal(episodes[0].actions, torch.as_tensor(data["action"][:first]).numpy())
    assert all(e.terminations[-1] or e.truncations[-1] for e in episodes)
    with pytest.raises(UserError, match="not a gymnasium env"):
        export_minari(_cartpole_dataset(tmp_path), "cartpole/native-v0", out_dir=tmp_path / "minari")


def _cartpole_dataset(tmp_path: Path) -> Path:
    """A tiny dataset of the native (non-gymnasium) cartpole env, written by hand."""
    n, t = 1, 4
    td = TensorDict(
        {
            "observation": torch.zeros(n, t, 4),
            "action": torch.zeros(n, t, dtype=torch.int64),
            "next": {
                "observation": torch.zeros(n, t, 4),
                "reward": torch.ones(n, t, 1),
                "done": torch.zeros(n, t, 1, dtype=torch.bool),
            },
        },
        [n, t],
    )
    info = {
        "env": "cartpole",
        "demonstrator": "hand",
        "env_config": {"adapter": "cartpole"},
        "observation": describe_observation((4,), torch.float32),
        "action": describe_action_spec(Categorical(2)),
    }
    writer = DatasetWriter(tmp_path / "native", n, t, td, info)
    writer.write(td)
    return writer.finish(window=2)[0]


# ---------------------------------------------------------------------------- continuous actions
def test_every_il_algorithm_runs_on_continuous_actions(tmp_path):
    """BC (nll and mse), DAgger and GAIL on Pendulum-v1 from a hand-written dataset of its spaces."""
    n, t = 2, 64
    g = torch.Generator().manual_seed(0)
    done = torch.zeros(n, t, 1, dtype=torch.bool)
    done[:, -1] = True
    td = TensorDict(
        {
            "observation": torch.randn(n, t, 3, generator=g),
            "action": torch.rand(n, t, 1, generator=g) * 4 - 2,
            "next": {
                "observation": torch.randn(n, t, 3, generator=g),
                "reward": -torch.rand(n, t, 1, generator=g),
                "done": done,
            },
        },
        [n, t],
    )
    spec = Bounded(-2 * torch.ones(1), 2 * torch.ones(1), (1,))
    info = {
        "env": "gym",
        "demonstrator": "hand",
        "observation": describe_observation((3,), torch.float32),
        "action": describe_action_spec(spec),
    }
    writer = DatasetWriter(tmp_path / "pendulum", n, t, td, info)
    writer.write(td)
    dataset, _ = writer.finish(window=16)
    pendulum = [
        "env=gym",
        "env.id=Pendulum-v1",
        "env.num_envs=2",
        "algo.steps_per_batch=16",
        "train.frames=64",
        "metrics.window=16",
        "eval.every=0",
        "checkpoint.every=64",
        "progress=none",
        f"algo.dataset={dataset}",
    ]
    for i, algo in enumerate(
        [
            "algo=bc",
            "algo=bc algo.loss=mse",
            "algo=dagger algo.aggregate_every=32 algo.expert_epochs=1 algo.epochs=1",
            "algo=gail algo.bc_epochs=1",
        ]
    ):
        summary = run_config([*algo.split(), *pendulum], tmp_path / f"run{i}")
        assert summary["frames"] == 64 and summary["demonstrations"]["average_episode_reward"] < 0, algo


# ---------------------------------------------------------------------------- issue 24: values checked, full disks
def _pendulum_dataset(root: Path, action: torch.Tensor) -> Path:
    """A hand-written dataset of Pendulum's spaces (actions in [-2, 2]) whose actions are `action` [2, 4, 1]."""
    n, t = action.shape[:2]
    td = TensorDict(
        {
            "observation": torch.zeros(n, t, 3),
            "action": action,
            "next": {
                "observation": torch.zeros(n, t, 3),
                "reward": -torch.ones(n, t, 1),
                "done": torch.zeros(n, t, 1, dtype=torch.bool),
            },
        },
        [n, t],
    )
    info = {
        "env": "gym",
        "demonstrator": "hand",
        "observation": describe_observation((3,), torch.float32),
        "action": describe_action_spec(PENDULUM),
    }
    writer = DatasetWriter(root, n, t, td, info)
    writer.write(td)
    return writer.finish(window=2)[0]


PENDULUM = Bounded(-2 * torch.ones(1), 2 * torch.ones(1), (1,))


@pytest.mark.parametrize(
    "bad, problem", [(5.0, "outside this env's bounds"), (float("nan"), "nan or inf"), (-float("inf"), "nan or inf")]
)
def test_a_dataset_with_continuous_actions_out_of_the_envs_bounds_is_refused(tmp_path, bad, problem):
    action = torch.full((2, 4, 1), 0.5)
    load_dataset(_pendulum_dataset(tmp_path / "good", action)).check((3,), PENDULUM)  # inside the bounds: accepted
    action[1, 2, 0] = bad
    demos = load_dataset(_pendulum_dataset(tmp_path / "bad", action))  # the action spec is needed to see it
    with pytest.raises(UserError, match=problem) as err:
        demos.check((3,), PENDULUM)
    assert "\n" not in str(err.value) and str(err.value).endswith("record the dataset again")


def test_recording_writes_zeros_where_the_file_system_cannot_allocate_ahead(tmp_path, monkeypatch):
    """posix_fallocate unsupported (EOPNOTSUPP): the memory maps' blocks are written as zeros instead, and the
    dataset is the same."""
    import errno

    import unified.datasets.writer as writer_module

    calls = []

    def unsupported(fd, offset, length):
        calls.append(length)
        raise OSError(errno.EOPNOTSUPP, "Operation not supported")

    monkeypatch.setattr(writer_module.os, "posix_fallocate", unsupported)
    action = torch.linspace(-1, 1, 8).reshape(2, 4, 1)
    demos = load_dataset(_pendulum_dataset(tmp_path, action))
    assert len(calls) == 8 and torch.equal(torch.as_tensor(demos.data["action"]), action.reshape(8, 1))


def test_a_recording_that_finds_no_room_leaves_nothing_behind(tmp_path, monkeypatch):
    import errno

    import unified.datasets.writer as writer_module

    def full(fd, offset, length):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(writer_module.os, "posix_fallocate", full)
    with pytest.raises(OSError) as err:
        _pendulum_dataset(tmp_path, torch.zeros(2, 4, 1))
    assert err.value.errno == errno.ENOSPC and err.value.filename == str(tmp_path / "dataset")
    assert list(tmp_path.iterdir()) == []
