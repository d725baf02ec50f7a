"""The episode evaluation protocol (eval.episodes, docs/metrics.md "Evaluation protocol"): each eval env copy runs
a quota of whole episodes fixed in advance (no bias to short episodes), the statistics are numpy's (population
std), an evaluation repeats its numbers and leaves the training RNGs as they were, eval.csv and summary.json hold
its episodes, mode=eval prints one line, and a run evaluated this way still resumes exactly."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from test_resume import BASE, assert_same, kill_at_update, killed_and_resumed
from torchrl.data import Binary, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from unified.common.errors import UserError
from unified.config.validation import validate
from unified.loop.experiment import Experiment, run_episodes
from unified.loop.state import rng_states
from unified.metrics.evaluation import episode_targets

from conftest import compose_config, outputs, run_cli, run_config, run_main


class Staircase(EnvBase):
    """Copy i's k-th episode (k = 0, 1, ...) lasts bases[i] + k steps, one reward a step; is_success (when asked
    for) is whether that episode's length is even. Copies of very different lengths, and each episode told apart."""

    def __init__(self, bases: list[int], success: bool = False):
        n = len(bases)
        super().__init__(batch_size=torch.Size([n]))
        self.bases, self.success = torch.tensor(bases), success
        self.episode = torch.full((n,), -1)
        self.t = torch.zeros(n, dtype=torch.long)
        obs = {"observation": Unbounded(shape=(n, 1))}
        if success:
            obs["is_success"] = Binary(shape=(n, 1), dtype=torch.bool)
        self.observation_spec = Composite(obs, shape=(n,))
        self.action_spec = Categorical(2, shape=(n,))
        self.reward_spec = Unbounded(shape=(n, 1))

    def _out(self, done: torch.Tensor) -> dict:
        out = {"observation": self.t[:, None].float(), "done": done[:, None], "terminated": done[:, None]}
        if self.success:
            out["is_success"] = (done & (self.t % 2 == 0))[:, None]
        return out

    def _reset(self, td):
        mask = torch.ones(self.batch_size, dtype=torch.bool)
        if td is not None and "_reset" in td.keys():
            mask = td["_reset"].reshape(self.batch_size)
        self.episode[mask] += 1
        self.t[mask] = 0
        return TensorDict(self._out(torch.zeros(self.batch_size, dtype=torch.bool)), batch_size=self.batch_size)

    def _step(self, td):
        self.t += 1
        done = self.t >= self.bases + self.episode
        return TensorDict({**self._out(done), "reward": torch.ones(*self.batch_size, 1)}, batch_size=self.batch_size)

    def _set_seed(self, seed):
        return seed


def act(td):
    return td.set("action", torch.zeros(td.batch_size, dtype=torch.long))


def test_each_copy_runs_its_fixed_quota_of_its_first_episodes():
    assert episode_targets(7, 2) == [3, 4] and episode_targets(10, 3) == [3, 3, 4] and sum(episode_targets(5, 8)) == 5
    # copy 0 ends an episode every 2-4 steps, copy 1 every 30-33: counting the first 7 episodes to end would be
    # copy 0's alone; the quota takes the first 3 of copy 0 and the first 4 of copy 1
    episodes = run_episodes(Staircase([2, 30]), act, episodes=7, max_steps=1000)
    assert episodes.envs == [0, 0, 0, 1, 1, 1, 1]
    assert episodes.lengths == [2, 3, 4, 30, 31, 32, 33]
    assert episodes.returns == [float(n) for n in episodes.lengths]
    assert episodes.steps == 30 + 31 + 32 + 33  # it stops once the slow copy met its quota
    assert episodes.successes is None and episodes.success_rate is None  # the env reports no is_success


def test_statistics_are_numpys_population_ones_and_mode_evals_line():
    episodes = run_episodes(Staircase([3, 10, 50]), act, episodes=5, max_steps=1000)
    assert episodes.lengths == [3, 10, 11, 50, 51]  # quotas 1, 2, 2
    returns = np.array(episodes.returns)
    assert episodes.return_mean == pytest.approx(returns.mean()) and episodes.return_std == pytest.approx(returns.std())
    assert episodes.return_std != pytest.approx(returns.std(ddof=1))
    assert episodes.length_std == pytest.approx(np.std(episodes.lengths))
    assert episodes.line() == (
        f"return {returns.mean():.1f} +- {returns.std():.1f} over 5 episodes "
        f"(length {returns.mean():.0f} +- {returns.std():.0f})"
    )
    block = episodes.summary()
    assert block["returns"] == episodes.returns and block["lengths"] == episodes.lengths and block["episodes"] == 5


def test_is_success_at_an_episodes_end_gives_the_success_rate():
    episodes = run_episodes(Staircase([2, 5], success=True), act, episodes=4, max_steps=1000)
    assert episodes.lengths == [2, 3, 5, 6]
    assert episodes.successes == [True, False, False, True] and episodes.success_rate == 0.5
    assert episodes.line().endswith(", success rate 0.50")


def test_an_env_whose_episodes_never_end_is_one_line_naming_eval_max_steps():
    with pytest.raises(UserError) as info:
        run_episodes(Staircase([2, 10**9]), act, episodes=4, max_steps=50)
    message = str(info.value)
    assert "\n" not in message and "eval.max_steps=50" in message and "2 episodes ended" in message


@pytest.mark.parametrize("value", ["0", "-1", "nan", "1e30"])
def test_eval_episodes_out_of_range_is_refused_in_one_line(tmp_path, value):
    result = run_main(f"eval.episodes={value}", "progress=none", cwd=tmp_path)  # nan, 1e30: no integer (Hydra)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, result.stderr
    assert lines[0].startswith("unified-run: error: ") and f"eval.episodes={value}" in lines[0], lines[0]
    assert not list(tmp_path.iterdir())  # refused before any folder


def test_eval_max_steps_must_be_positive():
    with pytest.raises(UserError, match="^eval.max_steps=0 must be positive"):
        validate(compose_config(["eval.episodes=3", "eval.max_steps=0"]))


EPISODES = ["env=cartpole", "algo=ppo", "env.eval_num_envs=3", "eval.episodes=5", "progress=none"]


def test_an_evaluation_repeats_its_numbers_and_leaves_the_training_rngs_alone(tmp_path):
    experiment = Experiment(compose_config(EPISODES), tmp_path / "run")
    before = rng_states()
    first, second = experiment.evaluate_episodes(), experiment.evaluate_episodes()
    after = rng_states()
    assert torch.equal(before["torch"], after["torch"]) and before["python"] == after["python"]
    assert np.array_equal(before["numpy"]["keys"], after["numpy"]["keys"])
    assert first.count == 5 and first.envs == [0, 1, 1, 2, 2]  # quotas 1, 2, 2
    assert (first.returns, first.lengths) == (second.returns, second.lengths)
    experiment.cfg.eval.deterministic = False  # the policy's samples, from the eval seed: also repeatable
    sampled, again = experiment.evaluate_episodes(), experiment.evaluate_episodes()
    assert sampled.returns == again.returns and not sampled.deterministic
    assert sampled.returns != first.returns  # an untrained policy's samples are not its mode


def test_the_steps_window_samples_with_eval_deterministic_false(tmp_path):
    experiment = Experiment(compose_config(["env=cartpole", "algo=ppo", "eval.steps=200"]), tmp_path / "run")
    greedy = experiment.evaluate()
    experiment.cfg.eval.deterministic = False
    before = rng_states()
    sampled, again = experiment.evaluate(), experiment.evaluate()
    assert torch.equal(before["torch"], rng_states()["torch"])
    assert sampled.episode_return == again.episode_return != greedy.episode_return


def test_eval_csv_and_summary_hold_the_episodes_and_the_steps_window_is_unchanged(tmp_path):
    tiny = ["train.frames=256", "env.num_envs=2", "algo.steps_per_batch=64", "eval.every=128", "metrics.window=16"]
    summary = run_config([*EPISODES, *tiny], tmp_path / "episodes")
    with open(tmp_path / "episodes" / "eval.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == [
        *("window", "frames", "seconds", "reward", "episode_return"),
        *("episodes", "return_mean", "return_std", "length_mean", "length_std", "success_rate"),
    ]
    assert [row["frames"] for row in rows] == ["128", "256"]
    block = json.loads((tmp_path / "episodes" / "summary.json").read_text())["evaluation"]
    assert block == summary["evaluation"] and len(block["returns"]) == len(block["lengths"]) == 5
    last = rows[-1]
    assert last["episodes"] == "5" and last["success_rate"] == ""  # cartpole reports no is_success
    assert float(last["return_mean"]) == pytest.approx(np.mean(block["returns"]))
    assert float(last["return_std"]) == pytest.approx(np.std(block["returns"]))
    assert float(last["length_mean"]) == pytest.approx(np.mean(block["lengths"]))
    assert float(last["reward"]) == float(last["episode_return"]) == float(last["return_mean"])
    # without eval.episodes: the thesis's eval.steps window, its columns and summary as before
    plain = [o for o in EPISODES if not o.startswith("eval.episodes")]
    summary = run_config([*plain, *tiny, "eval.steps=20"], tmp_path / "steps")
    with open(tmp_path / "steps" / "eval.csv", newline="") as fh:
        assert next(csv.reader(fh)) == ["window", "frames", "seconds", "reward", "episode_return"]
    assert "evaluation" not in summary


def test_mode_eval_prints_one_line_and_defaults_to_ten_episodes(tmp_path):
    run_config(["env=cartpole", "algo=ppo", "train.frames=128", "eval.every=0", "progress=none"], tmp_path / "run")
    result = run_cli(
        "mode=eval", f"checkpoint.load={tmp_path / 'run'}", f"hydra.run.dir={tmp_path / 'e'}", cwd=tmp_path
    )
    assert result.returncode == 0, result.stderr
    block = json.loads((tmp_path / "e" / "summary.json").read_text())["evaluation"]
    returns, lengths = np.array(block["returns"]), np.array(block["lengths"])
    assert block["episodes"] == len(returns) == 10 and block["deterministic"] is True
    assert result.stdout.splitlines() == [
        f"return {returns.mean():.1f} +- {returns.std():.1f} over 10 episodes "
        f"(length {lengths.mean():.0f} +- {lengths.std():.0f})"
    ]


def test_a_run_evaluated_by_episodes_resumes_exactly(tmp_path, monkeypatch):
    overrides = [*BASE, "algo=ppo", "env=cartpole_seed", "eval.episodes=3", "env.eval_num_envs=2", "eval.every=64"]
    run_config(overrides, tmp_path / "full")
    resumed = killed_and_resumed(tmp_path, monkeypatch, overrides, lambda m: kill_at_update(m, "ppo", 7))
    full = outputs(tmp_path / "full")
    assert len(full["eval"]) == 16 and full["eval"][0]["episodes"] == "3"
    assert_same(outputs(resumed), full)
