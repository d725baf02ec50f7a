"""First contact: every registered env option (conf/env/*.yaml) x every registered algorithm, with the
default network=auto and tiny budgets, in-process. A pair whose action type the algorithm cannot act
on, or whose observations no network it works with can take (GAIL on frames), must be refused in one
line; every other pair trains. IL algorithms learn from one tiny dataset per env, recorded once
(module scope) from a tiny PPO run on it. An env whose engine is not installed is skipped, saying so."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import pytest
import torch

from unified.algorithms import ALGORITHMS
from unified.algorithms.base import accepted_networks, check_supported
from unified.common.errors import UserError
from unified.common.specs import is_discrete
from unified.config.run_folder import load_run_config
from unified.config.settings import CONF_DIR
from unified.envs import make_env
from unified.envs.base import observation_shape
from unified.networks import NETWORKS

from conftest import compose_config, run_config

ENV_OPTIONS = sorted(p.stem for p in (Path(CONF_DIR) / "env").glob("*.yaml"))
ALGOS = list(ALGORITHMS)

# a few batches of 2 envs, no evaluations or checkpoints on the way, small networks (network=auto keeps them)
BUDGET = [
    "train.frames=64",
    "env.num_envs=2",
    "eval.every=0",
    "eval.steps=8",
    "checkpoint.every=1000000",
    "metrics.window=16",
    "progress=none",
    "network.hidden=[16,16]",
    "network.encoder=nips",
]
# the algorithms' own knobs, set where the algorithm's schema has them: every stage reached within 64 frames
TINY_ALGO = {
    "steps_per_batch": 16,
    "batch_size": 16,
    "bc_batch_size": 16,
    "updates_per_batch": 1,
    "learning_starts": 32,
    "buffer_size": 256,
    "epochs": 1,
    "minibatches": 1,
    "bc_epochs": 1,
    "expert_epochs": 1,
    "aggregate_every": 32,
}
# envs drawn smaller where their schema allows it (Catch's screen)
TINY_ENV = {"size": 36}


def _fields(schema: type) -> set[str]:
    return {f.name for f in dataclasses.fields(schema)}


def algo_overrides(algo: str) -> list[str]:
    fields = _fields(ALGORITHMS[algo].config)
    return [f"algo={algo}", *(f"algo.{k}={v}" for k, v in TINY_ALGO.items() if k in fields)]


@functools.lru_cache(maxsize=None)
def env_facts(env: str):
    """(overrides, observation shape, action spec) of one env option, or the reason it cannot run here."""
    cfg = compose_config([f"env={env}"])
    from unified.envs import ENVS

    fields = _fields(ENVS[cfg.env.adapter].config)
    overrides = [f"env={env}", *(f"env.{k}={v}" for k, v in TINY_ENV.items() if k in fields)]
    cfg = compose_config(overrides)
    try:
        built = make_env(cfg.env, 1, torch.device("cpu"), 0)
    except ImportError as err:
        return f"env={env}: its engine is not installed ({err})"
    except UserError as err:
        if "not installed" in str(err) or "install" in str(err):
            return f"env={env}: its engine is not installed ({err})"
        raise
    try:
        return overrides, observation_shape(built), built.action_spec_unbatched
    finally:
        built.close()


def facts_or_skip(env: str):
    facts = env_facts(env)
    if isinstance(facts, str):
        pytest.skip(facts)
    return facts


@pytest.fixture(scope="module")
def datasets(tmp_path_factory):
    """env option -> a tiny recorded dataset of it (a 64-frame PPO run's policy, 64 frames), made on first use."""
    root, made = tmp_path_factory.mktemp("grid_datasets"), {}

    def get(env: str) -> str:
        if env not in made:
            overrides = facts_or_skip(env)[0]
            run_config([*overrides, *algo_overrides("ppo"), *BUDGET], root / env / "expert")
            run_config(
                [
                    *overrides,
                    "mode=record",
                    f"checkpoint.load={root / env / 'expert'}",
                    "record.frames=64",
                    "progress=none",
                ],
                root / env / "record",
            )
            made[env] = str(root / env / "record")
        return made[env]

    return get


def refusal(algo: str, env: str, obs_shape, action_spec):
    """The one line a pair is refused with (None: it must train), from the algorithm's and networks' declarations."""
    cls = ALGORITHMS[algo].target
    chosen = NETWORKS["auto"].target.choose(obs_shape)
    try:
        check_supported(cls, algo, chosen, env, action_spec, obs_shape, "auto")
    except UserError as err:
        return str(err)
    return None


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("env", ENV_OPTIONS)
def test_every_env_with_every_algorithm(tmp_path, datasets, env, algo):
    overrides, obs_shape, action_spec = facts_or_skip(env)
    cls = ALGORITHMS[algo].target
    acts = cls.supports_discrete() if is_discrete(action_spec) else cls.supports_continuous()
    if not acts:  # refused from the specs alone, before anything is built: checked without a run
        with pytest.raises(UserError, match=f"algo={algo} needs (discrete|continuous) actions"):
            check_supported(cls, algo, "auto", env, action_spec, obs_shape)
        return
    args = [*overrides, *algo_overrides(algo), *BUDGET]
    if cls.needs_demonstrations:
        args.append(f"algo.dataset={datasets(env)}")
    expected = refusal(algo, env, obs_shape, action_spec)
    if expected is not None:  # e.g. GAIL on frames: no network it works with takes images
        assert not accepted_networks(cls, obs_shape)
        with pytest.raises(UserError) as err:
            run_config(args, tmp_path / "run")
        assert str(err.value) == expected and "\n" not in expected
        assert not (tmp_path / "run").exists()
        return
    summary = run_config(args, tmp_path / "run")
    assert summary["frames"] >= 64
    run_cfg = load_run_config(tmp_path / "run")
    assert run_cfg.network.name == NETWORKS["auto"].target.choose(obs_shape)  # the concrete network, not auto
    assert list(run_cfg.network.hidden) == [16, 16]
