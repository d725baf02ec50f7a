"""Hindsight experience replay (unified/algorithms/her.py): goals come from the same env copy's same episode,
at or after the sampled step, never from another copy, another episode or a row the ring overwrote; rewards
are the env's for the new goal; the share relabelled is k / (k + 1)."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers import HERReplayBuffer

from unified.algorithms.her import her_replay_buffer

from conftest import run_config, run_main

COPIES, STEPS = 3, 4


def goal_reward(achieved, desired):
    return -(achieved != desired).any(-1).float()


def rollout(batches: int, episode_lengths=(5, 7, 3), copies: int = COPIES, steps: int = STEPS, start: int = 0):
    """Collector-like batches [copies, steps]; copy c's episodes last episode_lengths[c] steps. The achieved goal
    after a step names its (copy, episode, step), so a relabelled goal says where it came from."""
    out = []
    for b in range(start, start + batches):
        time = b * steps + torch.arange(steps)  # [T]
        length = torch.tensor(episode_lengths[:copies]).unsqueeze(1)  # [N, 1]
        episode, step = time.unsqueeze(0) // length, time.unsqueeze(0) % length  # [N, T]
        copy = torch.arange(copies).unsqueeze(1).expand(copies, steps)
        achieved = torch.stack([copy, episode, step], -1).float()
        done = (step == length - 1).unsqueeze(-1)
        out.append(
            TensorDict(
                {
                    "observation": torch.zeros(copies, steps, 2),
                    "desired_goal": torch.full((copies, steps, 3), -1.0),
                    "achieved_goal": achieved - torch.tensor([0.0, 0.0, 1.0]),
                    "action": torch.zeros(copies, steps, 1),
                    "next": {
                        "observation": torch.zeros(copies, steps, 2),
                        "desired_goal": torch.full((copies, steps, 3), -1.0),
                        "achieved_goal": achieved,
                        "reward": torch.full((copies, steps, 1), -1.0),
                        "done": done,
                        "terminated": done,
                    },
                },
                batch_size=[copies, steps],
            )
        )
    return out


def check_goals(sample: TensorDict, strategy: str = "future"):
    """Every relabelled row's goal: its own copy and episode, and (future) at or after its own step."""
    relabelled = sample["desired_goal"][:, 0] >= 0
    assert relabelled.any()
    row, goal = sample["next", "achieved_goal"][relabelled], sample["desired_goal"][relabelled]
    assert torch.equal(goal[:, 0], row[:, 0]), "a goal from another env copy"
    assert torch.equal(goal[:, 1], row[:, 1]), "a goal from another episode"
    if strategy == "future":
        assert (goal[:, 2] >= row[:, 2]).all(), "a goal from the past"
    assert torch.equal(sample["next", "desired_goal"][relabelled], goal)
    reward = sample["next", "reward"][relabelled].squeeze(-1)
    assert torch.equal(reward, goal_reward(row, goal))
    return relabelled


@pytest.mark.parametrize("strategy", ["future", "final", "episode"])
def test_goals_come_from_the_same_copy_and_episode(strategy):
    torch.manual_seed(0)
    buffer = her_replay_buffer(1000, 256, "cpu", goal_reward, her_k=4, strategy=strategy)
    for batch in rollout(10):
        buffer.extend(batch)
    relabelled = 0
    for _ in range(20):
        relabelled += int(check_goals(buffer.sample(), strategy).sum())
    assert relabelled == 20 * int(256 * 4 / 5)  # k / (k + 1) of every batch
    if strategy == "final":  # the last step of a finished episode, or the copy's newest (an open episode)
        sample = buffer.sample()
        relabelled = sample["desired_goal"][:, 0] >= 0
        goal, row = sample["desired_goal"][relabelled], sample["next", "achieved_goal"][relabelled]
        length = torch.tensor([5.0, 7.0, 3.0])[row[:, 0].long()]
        newest = torch.tensor(10 * STEPS - 1.0)
        assert ((goal[:, 2] == length - 1) | (goal[:, 1] * length + goal[:, 2] == newest)).all()


def test_goals_never_come_from_rows_the_ring_overwrote():
    """A capacity that is no multiple of a batch: the ring cuts copies' episodes at different steps."""
    torch.manual_seed(1)
    buffer = her_replay_buffer(50, 512, "cpu", goal_reward, her_k=4, strategy="episode")
    for batch in rollout(23):
        buffer.extend(batch)
    held = buffer.storage[:]
    present = {tuple(x) for x in held["next", "achieved_goal"].tolist()}
    for _ in range(10):
        sample = buffer.sample()
        relabelled = check_goals(sample, "episode")
        assert all(tuple(g) in present for g in sample["desired_goal"][relabelled].tolist())


def test_torchrls_buffer_alone_leaks_goals_across_copies():
    """The failure the per-copy lookup prevents: TorchRL's HERReplayBuffer over the same flat rows draws goals of
    other copies (its episodes are runs of rows between done flags)."""
    torch.manual_seed(0)
    plain = HERReplayBuffer(
        lambda td: goal_reward(td["next", "achieved_goal"], td["desired_goal"]).unsqueeze(-1),
        her_ratio=0.8,
        achieved_goal_key=("next", "achieved_goal"),
        storage=LazyTensorStorage(1000),
        batch_size=256,
    )
    for batch in rollout(10):
        plain.extend(batch.reshape(-1))
    with pytest.raises(AssertionError, match="another"):
        for _ in range(5):
            check_goals(plain.sample())


def test_unrelabelled_rows_and_plain_sampling_are_untouched():
    torch.manual_seed(0)
    buffer = her_replay_buffer(1000, 100, "cpu", goal_reward, her_k=1, strategy="future")
    for batch in rollout(5):
        buffer.extend(batch)
    sample = buffer.sample()
    kept = sample["desired_goal"][:, 0] < 0
    assert int(kept.sum()) == 50
    assert (sample["next", "reward"][kept] == -1).all()


def test_a_batch_of_another_layout_is_refused():
    buffer = her_replay_buffer(100, 8, "cpu", goal_reward, her_k=4, strategy="future")
    buffer.extend(rollout(1)[0])
    with pytest.raises(ValueError, match="holds batches"):
        buffer.extend(rollout(1, copies=2)[0])
    with pytest.raises(ValueError, match="num_envs, T"):
        buffer.extend(rollout(1)[0].reshape(-1))


def test_it_is_a_plain_round_robin_buffer_to_checkpoints():
    """Same rows as TorchRL's buffer fed the flattened batches: what buffer_store saves."""
    buffer = her_replay_buffer(30, 8, "cpu", goal_reward, her_k=4, strategy="future")
    plain = TensorDictReplayBuffer(storage=LazyTensorStorage(30), batch_size=8)
    for batch in rollout(6):
        buffer.extend(batch)
        plain.extend(batch.reshape(-1))
    assert torch.equal(buffer.storage[:]["next", "achieved_goal"], plain.storage[:]["next", "achieved_goal"])
    assert buffer.writer.state_dict() == plain.writer.state_dict()


@pytest.mark.parametrize(
    "overrides,says",
    [
        (["env=pendulum", "algo=sac"], "algo.her=true needs a goal env"),
        (["env=cartpole", "algo=dqn"], "algo.her=true needs a goal env"),
        (["env=cartpole", "algo=ppo"], "algo.her is an option of algo=sac|td3|ddpg|dqn"),
    ],
)
def test_her_where_it_cannot_run_is_one_line(tmp_path, overrides, says):
    result = run_main(*overrides, "algo.her=true", "train.frames=64", f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and says in lines[0] and "Traceback" not in result.stderr, result.stderr
    assert not (tmp_path / "run").exists()


def success_rates(run_dir) -> list[float]:
    import csv

    with open(run_dir / "eval.csv") as fh:
        return [float(row["success_rate"]) for row in csv.DictReader(fh)]


LEARN_BITFLIP = [
    "experiment=bitflip_dqn_her",
    "env.bits=10",
    "train.frames=2000",
    "eval.every=500",
    "checkpoint.every=1000000",
    "progress=none",
    "seed=0",
]


@pytest.mark.learning
def test_dqn_with_her_solves_bitflip_where_plain_dqn_does_not(tmp_path):
    """10 bits, 2000 frames (seed 0 reached 0.9 at 1500): with HER every greedy episode ends at the goal; without,
    the goal is never met at random, so nothing is learned."""
    run_config(LEARN_BITFLIP, tmp_path / "her")
    run_config([*LEARN_BITFLIP, "algo.her=false"], tmp_path / "plain")
    assert max(success_rates(tmp_path / "her")) >= 0.9
    assert max(success_rates(tmp_path / "plain")) == 0.0


@pytest.mark.learning
@pytest.mark.long
def test_sac_with_her_reaches_fetchreach(tmp_path):
    """experiment=fetchreach_sac_her (RL Zoo's SAC + HER values) on FetchReach-v4, seed 0: 10 greedy episodes
    succeed 9 times or more within RL Zoo's budget of 20k frames (seed 0 first did at 17k; about 12 minutes on 2
    shared cores: make test-long runs it, make test and CI leave it out)."""
    pytest.importorskip("gymnasium_robotics")
    run = tmp_path / "run"
    run_config(
        [
            "experiment=fetchreach_sac_her",
            "train.frames=20000",
            "eval.every=1000",
            "checkpoint.every=1000000",
            "threads=1",
            "progress=none",
            "seed=0",
        ],
        run,
    )
    assert max(success_rates(run)) >= 0.9


HER_PRESETS = [
    "bitflip_dqn_her",
    "fetchreach_sac_her",
    "fetchreach_td3_her",
    "fetchreach_ddpg_her",
    "fetchpush_sac_her",
    "pointmaze_sac_her",
    "antmaze_sac_her",
]


@pytest.mark.parametrize("preset", HER_PRESETS)
def test_every_her_preset_trains_a_few_relabelled_batches(tmp_path, preset):
    if preset != "bitflip_dqn_her":
        pytest.importorskip("gymnasium_robotics")
    tiny = [
        "train.frames=96",
        "algo.learning_starts=64",
        "algo.batch_size=16",
        "algo.buffer_size=1000",
        "network.hidden=[16,16]",
        "eval.every=0",
        "checkpoint.every=1000000",
        "progress=none",
    ]
    summary = run_config([f"experiment={preset}", *tiny], tmp_path / "run")
    assert summary["frames"] >= 96
