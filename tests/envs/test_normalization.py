"""env.normalize_obs / env.normalize_reward (unified/envs/normalization.py): the statistics update while
training, are read frozen by the eval env, saved in state.pt and restored exactly, used frozen by mode=eval and
folded into exports; metrics report the env's own rewards."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from unified import export
from unified.algorithms import ALGORITHMS
from unified.common.errors import UserError
from unified.envs import make_env
from unified.envs.base import normalization
from unified.envs.normalization import RAW_OBSERVATION, RAW_REWARD
from unified.loop import checkpoint as ckpt
from unified.loop.experiment import Experiment

from conftest import compose_config, outputs, run_config

NORMALIZED = ["env.normalize_obs=true", "env.normalize_reward=true"]
PPO = [
    "env=pendulum",
    "algo=ppo",
    "env.num_envs=4",
    "algo.steps_per_batch=16",
    "metrics.window=16",
    "eval.steps=20",
    "progress=none",
]
RESUMED = [*PPO, *NORMALIZED, "train.frames=512", "checkpoint.every=128", "checkpoint.every_seconds=null"]
RESUMED += ["eval.every=192"]


class Killed(BaseException):
    """The process dies here: no handler, no final checkpoint."""


def experiment(overrides, run_dir: Path) -> Experiment:
    return Experiment(compose_config(overrides), run_dir)


def statistics(exp: Experiment) -> dict:
    return exp.normalization.statistics_state()


def test_statistics_update_while_training_and_the_eval_env_reads_them_frozen(tmp_path):
    exp = experiment([*PPO, *NORMALIZED, "eval.every=0"], tmp_path)
    before = statistics(exp)
    exp.env.rollout(10, break_when_any_done=False)
    trained = statistics(exp)
    assert trained["obs_count"] > before["obs_count"] and not torch.equal(trained["obs_mean"], before["obs_mean"])
    assert trained["return_count"] > before["return_count"]
    eval_normalization = normalization(exp.eval_env)
    assert eval_normalization.frozen and eval_normalization.statistics is exp.normalization
    exp.evaluate()
    after = statistics(exp)
    assert all(torch.equal(after[k], trained[k]) for k in after)  # evaluating changed nothing
    rollout = exp.eval_env.rollout(5)
    loc, scale = exp.normalization.loc_scale()
    assert torch.equal(rollout["observation"], ((rollout[RAW_OBSERVATION] - loc) / scale).clamp(-10, 10))


def test_the_env_reward_stays_under_raw_reward_and_metrics_read_it(tmp_path):
    plain = make_env(compose_config(PPO).env, 2, torch.device("cpu"), 3)
    normed = make_env(compose_config([*PPO, *NORMALIZED]).env, 2, torch.device("cpu"), 3, gamma=0.9)
    actions = torch.rand(12, 2, 1) * 4 - 2
    plain.reset(), normed.reset()
    for action in actions:
        a = plain.step(plain.fake_tensordict().set("action", action))
        b = normed.step(normed.fake_tensordict().set("action", action))
        assert torch.equal(b["next", RAW_REWARD], a["next", "reward"])
        assert not torch.equal(b["next", "reward"], a["next", "reward"])
    # the same seed without reward normalisation: the first batch's window (before any update) is the same
    rows = [outputs(run_dir)["metrics"][0] for run_dir in _runs(tmp_path)]
    assert rows[0] == rows[1]


def _runs(tmp_path):
    short = [*PPO, "train.frames=64", "eval.every=0", "checkpoint.every=64"]
    for name, extra in (("plain", []), ("normed", ["env.normalize_reward=true"])):
        run_config([*short, *extra], tmp_path / name)
        yield tmp_path / name


def test_a_killed_run_resumes_with_the_same_statistics_and_outputs(tmp_path, monkeypatch):
    run_config(RESUMED, tmp_path / "whole")
    update, calls = ALGORITHMS["ppo"].target.update, [0]

    def dying(self, *args, **kwargs):
        calls[0] += 1
        if calls[0] == 5:  # after the first checkpoint (128 frames = 2 batches), before the second
            raise Killed
        return update(self, *args, **kwargs)

    with monkeypatch.context() as m:
        m.setattr(ALGORITHMS["ppo"].target, "update", dying)
        with pytest.raises(Killed):
            run_config(RESUMED, tmp_path / "killed")
    run_config(["resume=true"], tmp_path / "killed")
    whole, resumed = outputs(tmp_path / "whole"), outputs(tmp_path / "killed")
    for key in ("metrics", "eval", "updates", "frames"):
        assert whole[key] == resumed[key], key
    for name, params in whole["weights"].items():
        for key, value in params.items():
            assert torch.equal(value, resumed["weights"][name][key]), (name, key)
    saved = [
        torch.load(ckpt.find_checkpoint(d) / "state.pt", weights_only=True)["normalization"]
        for d in (tmp_path / "whole", tmp_path / "killed")
    ]
    assert saved[0]["obs_count"] > 500  # every training step counted, none of the evaluations
    assert all(torch.equal(saved[0][k], saved[1][k]) for k in saved[0])


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("norm") / "run"
    run_config([*PPO, *NORMALIZED, "train.frames=256", "eval.every=0", "checkpoint.every=256"], run_dir)
    return run_dir


def test_mode_eval_uses_the_saved_statistics_frozen(trained):
    saved = torch.load(ckpt.find_checkpoint(trained) / "state.pt", weights_only=True)["normalization"]
    exp = experiment([*PPO, *NORMALIZED, "eval.every=0"], trained)
    exp.load_weights(str(trained), full=False)
    assert exp.normalization.frozen
    assert all(torch.equal(statistics(exp)[k], saved[k]) for k in saved)
    rollout = exp.env.rollout(8, break_when_any_done=False)  # mode=record's env: frozen, rewards as the env's
    assert all(torch.equal(statistics(exp)[k], saved[k]) for k in saved)
    assert torch.equal(rollout["next", "reward"], rollout["next", RAW_REWARD])
    exp.evaluate()
    assert all(torch.equal(statistics(exp)[k], saved[k]) for k in saved)


def test_an_export_normalises_as_mode_eval(trained, tmp_path):
    path, metadata = export.export_run(trained, "torchscript", out=str(tmp_path / "policy.pt"))
    saved = torch.load(ckpt.find_checkpoint(trained) / "state.pt", weights_only=True)["normalization"]
    assert metadata["normalization"]["clip"] == 10.0
    assert torch.allclose(torch.tensor(metadata["normalization"]["loc"]), saved["obs_mean"].float())
    exp = experiment([*PPO, *NORMALIZED, "eval.every=0", "env.eval_num_envs=1"], trained)
    exp.load_weights(str(trained), full=False)
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = exp.eval_env.rollout(30, exp.algo.collect_policy, break_when_any_done=False).reshape(-1)
        actions = torch.jit.load(str(path))(rollout[RAW_OBSERVATION])
    assert torch.allclose(actions, rollout["action"], atol=1e-5)
    loc, scale = exp.normalization.loc_scale()
    assert not torch.allclose(loc, torch.zeros_like(loc)) and not torch.allclose(scale, torch.ones_like(scale))


def test_a_recording_holds_the_envs_own_observations_and_no_replay_buffer_keeps_them(trained, tmp_path):
    from unified.datasets import load_dataset

    record = tmp_path / "record"
    run_config([*PPO, *NORMALIZED, "mode=record", f"checkpoint.load={trained}", "record.frames=64"], record)
    data = load_dataset(record).data
    for key in ("observation", ("next", "observation")):
        cos, sin = data[key][:, 0], data[key][:, 1]  # Pendulum's own observations lie on the unit circle
        assert torch.allclose(cos**2 + sin**2, torch.ones_like(cos), atol=1e-5), key
    exp = experiment(["env=pendulum", "algo=sac", "env.num_envs=2", "env.normalize_obs=true"], tmp_path / "sac")
    batch = exp.env.rollout(4, break_when_any_done=False)
    assert RAW_OBSERVATION in batch.keys()
    exp.algo.store_batch(batch, exp.replay_buffer)
    assert RAW_OBSERVATION not in exp.replay_buffer.sample(4).keys()


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["env=catch", "algo=dqn", "env.normalize_obs=true"], "image observations"),
        (["env=pendulum", "algo=ppo", "env.normalize_reward=true", "collector.workers=2"], "normalize"),
    ],
)
def test_bad_normalisation_settings_are_one_line(tmp_path, overrides, message):
    with pytest.raises(UserError) as err:
        run_config([*overrides, "train.frames=64", "eval.every=0", "progress=none"], tmp_path / "run")
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_normalisation_switch_must_be_a_boolean():
    with pytest.raises(Exception, match="normalize_obs"):  # Hydra's merge error; the CLI prints it in one line
        compose_config(["env=pendulum", "env.normalize_obs=maybe"])
