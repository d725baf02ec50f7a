"""Hydra's view of the config: the schemas of `Config` and of every registered env, algorithm and
network option, stored in its ConfigStore, and a compose that runs as `unified-run` would. Above the
registries (it imports them all), so that the schema dataclasses in unified.config import none."""

from __future__ import annotations

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig

from unified.config import CONF_DIR, Config, LoggerConfig, MetricsConfig


def store_schemas() -> None:
    """Stores `Config` and every registered component's schema in Hydra's ConfigStore."""
    from unified.algorithms import ALGORITHMS
    from unified.envs import ENVS
    from unified.networks import NETWORKS

    cs = ConfigStore.instance()
    cs.store(name="config_schema", node=Config)
    for registry in (ENVS, ALGORITHMS, NETWORKS):
        for entry in registry.entries():
            cs.store(group=f"schema/{registry.kind}", name=entry.name, node=entry.config)
    cs.store(group="schema/metrics", name="thesis", node=MetricsConfig)
    cs.store(group="schema/logger", name="logger", node=LoggerConfig)


def compose_config(overrides: list[str], return_hydra_config: bool = False) -> DictConfig:
    """The config `unified-run OVERRIDES` would run, composed in-process (tests, benchmarks); with
    `return_hydra_config`, its `hydra` node too (the run folder's name, hydra.run.dir)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    store_schemas()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("config", overrides=overrides, return_hydra_config=return_hydra_config)
