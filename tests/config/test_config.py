"""Every config option composes, and the typed schemas catch mistakes before any work starts."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra.errors import ConfigCompositionException
from omegaconf.errors import ValidationError

from unified.algorithms import ALGORITHMS
from unified.envs import ENVS
from unified.networks import NETWORKS

from conftest import CONF, compose_config

GROUPS = ["env", "algo", "network", "metrics", "logger"]


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (Path(CONF) / group).glob("*.yaml"))


@pytest.mark.parametrize("group,option", [(g, o) for g in GROUPS for o in options(g)])
def test_every_option_composes(group, option):
    cfg = compose_config([f"{group}={option}"])
    assert cfg[group].name, f"{group}={option} has no name"


@pytest.mark.parametrize(
    "preset", [o for o in options("experiment") if not o.startswith("thesis_")]
)  # thesis_*: test_thesis_configs.py
def test_every_experiment_preset_composes_and_sets_its_groups(preset):
    cfg = compose_config([f"experiment={preset}"])
    named = f"{cfg.env.name}_{cfg.algo.name}"  # ENV_ALGO, or ENV_ALGO_SOURCE (halfcheetah_ppo_zoo: RL Zoo's settings)
    assert preset == named or preset.startswith(f"{named}_"), (preset, named)


def test_every_registered_component_has_a_yaml():
    for registry, group in ((ALGORITHMS, "algo"), (NETWORKS, "network")):
        assert set(registry) <= set(options(group)), f"{group}: registered without a yaml"
    adapters = {compose_config([f"env={o}"]).env.adapter for o in options("env")}
    assert adapters <= set(ENVS)


def test_defaults_are_the_thesis_cartpole_with_ppo():
    cfg = compose_config([])
    assert (cfg.env.name, cfg.algo.name, cfg.network.name) == ("cartpole_seed", "ppo", "auto")
    assert cfg.env.max_steps == 200 and cfg.env.end_penalty == -50


def test_unknown_key_fails_at_composition():
    with pytest.raises(ConfigCompositionException):
        compose_config(["algo.learning_rate=0.1"])


def test_wrong_type_fails_at_composition():
    with pytest.raises((ConfigCompositionException, ValidationError)):
        compose_config(["train.frames=lots"])
    with pytest.raises((ConfigCompositionException, ValidationError)):
        compose_config(["algo=dqn", "algo.exploration=sometimes"])


def test_overrides_reach_the_schema_types():
    cfg = compose_config(["algo=dqn", "algo.exploration=dropout", "algo.target_network=false", "env.frame_stack=3"])
    assert cfg.algo.exploration.value == "dropout" and cfg.algo.target_network is False
    assert cfg.env.frame_stack == 3


def test_gym_runs_are_named_by_their_gymnasium_id():
    from unified.api import default_run_dir

    overrides = ["env=gym", "env.id=Acrobot-v1"]
    assert compose_config(overrides).env.name == "gym_Acrobot-v1"
    assert default_run_dir(overrides).name.endswith("_gym_Acrobot-v1_ppo")  # the run folder, as unified-run names it
    assert compose_config(["env=gym", "env.id=Acrobot-v1", "env.name=acro"]).env.name == "acro"  # a name given wins
