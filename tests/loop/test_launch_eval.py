"""mode=eval / mode=record take env, algo and network from the checkpoint's run (its config.yaml)
unless the command line names them; a named one that does not fit the checkpoint is refused in one line."""

from __future__ import annotations

import pytest

from unified.config.run_folder import load_run_config
from unified.config.schemas import compose_config as _compose_config

from conftest import run_config, run_main

TRAIN = [
    "env=pendulum",
    "algo=ddpg",
    "env.num_envs=2",
    "train.frames=64",
    "algo.learning_starts=32",
    "algo.steps_per_batch=16",
    "eval.every=0",
    "eval.steps=8",
    "checkpoint.every=1000000",
    "metrics.window=16",
    "progress=none",
    "network.hidden=[16,16]",
]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A tiny run that used none of the default groups (env=pendulum algo=ddpg, network=auto: mlp)."""
    run = tmp_path_factory.mktemp("eval") / "ddpg"
    run_config(TRAIN, run)
    return run


def test_eval_takes_env_algo_and_network_from_the_run(trained, tmp_path):
    out = tmp_path / "eval"
    result = run_main(
        "mode=eval", f"checkpoint.load={trained}", "eval.steps=8", "progress=none", f"hydra.run.dir={out}", cwd=tmp_path
    )
    assert result.returncode == 0, result.stderr
    assert "| pendulum | ddpg |" in result.stdout
    cfg = load_run_config(out)
    assert (cfg.env.name, cfg.env.id, cfg.algo.name, cfg.network.name, list(cfg.network.hidden)) == (
        "pendulum",
        "Pendulum-v1",
        "ddpg",
        "mlp",
        [16, 16],
    )


def test_the_eval_folder_is_named_by_the_run_it_evaluates(trained, tmp_path):
    result = run_main("mode=eval", f"checkpoint.load={trained}", "eval.steps=8", "progress=none", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    (folder,) = [p.parent for p in (tmp_path / "outputs").rglob("config.yaml")]
    assert folder.name.endswith("_pendulum_ddpg")  # not the default groups' cartpole_seed_ppo
    # a group the command line names keeps its own name: env from the run, algo from the command line
    cfg = _compose_config(["mode=eval", f"checkpoint.load={trained}", "algo=td3"], return_hydra_config=True)
    assert str(cfg.hydra.run.dir).endswith("_pendulum_td3")


def test_keys_inside_a_taken_group_apply_on_top_of_the_run(trained, tmp_path):
    out = tmp_path / "eval"
    result = run_main(
        "mode=eval",
        f"checkpoint.load={trained}",
        "env.eval_num_envs=2",
        "eval.steps=8",
        "progress=none",
        f"hydra.run.dir={out}",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    cfg = load_run_config(out)
    assert (cfg.env.name, cfg.env.eval_num_envs) == ("pendulum", 2)


def test_record_takes_them_too(trained, tmp_path):
    out = tmp_path / "record"
    result = run_main(
        "mode=record",
        f"checkpoint.load={trained}",
        "record.frames=16",
        "progress=none",
        f"hydra.run.dir={out}",
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert (out / "dataset").is_dir() and load_run_config(out).env.name == "pendulum"


def test_a_named_env_that_does_not_fit_the_checkpoint_is_one_line(trained, tmp_path):
    out = tmp_path / "eval"
    result = run_main(
        "mode=eval", f"checkpoint.load={trained}", "env=cartpole", "progress=none", f"hydra.run.dir={out}", cwd=tmp_path
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0] == (
        f"unified-run: error: checkpoint.load={trained} was trained with env=pendulum algo=ddpg network=mlp, which "
        "does not fit env=cartpole (algo=ddpg needs continuous actions, env=cartpole has discrete ones); "
        "drop env=cartpole to eval it as trained"
    )
    assert not out.exists()


def test_a_named_env_of_another_shape_is_refused_by_the_checkpoint(trained, tmp_path):
    result = run_main(
        "mode=eval",
        f"checkpoint.load={trained}",
        "env=halfcheetah",
        "progress=none",
        f"hydra.run.dir={tmp_path / 'e'}",
        cwd=tmp_path,
    )
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert (
        "was made with env=pendulum, this run has env=halfcheetah; run with env=pendulum algo=ddpg network=mlp"
        in result.stderr
    )


def test_replay_reads_the_concrete_network_from_the_run(trained, tmp_path):
    """config.yaml names the network network=auto picked (mlp), so unified-replay rebuilds that one."""
    from unified.replay.cli import replay

    path, episodes = replay(trained, out=str(tmp_path / "replay.rrd"), max_steps=8)
    assert path.is_file() and len(episodes) == 1
