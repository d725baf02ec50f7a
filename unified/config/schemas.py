"""Hydra's view of the config: the schemas of `Config` and of every registered env, algorithm and
network option, stored in its ConfigStore, and a compose that runs as `unified-run` would.

The options' schemas come from the registries, which import torch with their components. Composing
needs only the dataclasses, so `component_schemas` takes them from unified.config.schema_cache's description
when the registries are not imported yet: `unified-run --help` and a config mistake answer without
torch, and a run types its config with the registries' own classes once it starts (`with_registry_types`)."""

from __future__ import annotations

import importlib
import sys

from hydra.core.config_store import ConfigStore
from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from unified.common.errors import UserError
from unified.config import schema_cache
from unified.config.run_folder import checkpoint_run_folder
from unified.config.settings import CONF_DIR, Config, MetricsConfig

# the config groups whose schema is the chosen option's dataclass:
# group -> (module, registry, the key naming the option)
COMPONENTS = {
    "env": ("unified.envs", "ENVS", "adapter"),
    "algo": ("unified.algorithms", "ALGORITHMS", "name"),
    "network": ("unified.networks", "NETWORKS", "name"),
}

_schemas: dict[str, dict[str, type]] = {}  # component_schemas' answer for this process
# the cached description _schemas was rebuilt from, until a run has checked it against the registries (empty: none)
_unchecked: dict[str, dict] = {}
_stale: set[type] = set()  # classes rebuilt from a cached description that did not match the registries


def registry_schemas() -> dict[str, dict[str, type]]:
    """group -> option name -> config dataclass, from the registries (imports every component)."""
    schemas = {}
    for group, (module, registry_name, _) in COMPONENTS.items():
        registry = getattr(importlib.import_module(module), registry_name)
        schemas[group] = {entry.name: entry.config for entry in registry.entries()}
    return schemas


def component_schemas() -> dict[str, dict[str, type]]:
    """group -> option name -> config dataclass: the registries' when they are imported already, else the cached
    description of this source version (written from the registries the first time)."""
    if not _schemas:
        if all(module in sys.modules for module, _, _ in COMPONENTS.values()):
            _schemas.update(registry_schemas())
        else:
            key = schema_cache.source_key()
            cached, description, damaged = schema_cache.read(key)
            if cached is None:
                cached = registry_schemas()
                schema_cache.save(key, cached)
                if damaged:
                    schema_cache.report_rebuilt(key)
            else:
                _unchecked.update(description)
            _schemas.update(cached)
    return _schemas


def check_cached_description(cfg: DictConfig, overrides) -> DictConfig:
    """`cfg`, or when the cached description it was composed from differs from the registries' (a cache file edited
    with its checksum, or written by an install whose registries hold other options): the cache rewritten, one
    line on stderr (once per process), and `cfg`'s env / algo / network composed again from `overrides` on the
    registries' classes, so that the run gets their defaults and ranges (the rest of `cfg`, which the cache does
    not describe, is kept: a sweep's seed, resume=true). Imports the registries."""
    if _unchecked:
        _check_description()
    if not any(OmegaConf.get_type(cfg, group) in _stale for group in COMPONENTS if group in cfg):
        return cfg
    try:
        fresh = _recompose(list(overrides))
    except (HydraException, OmegaConfBaseException) as err:
        line = (str(err).strip().splitlines() or [type(err).__name__])[0][:120]
        raise UserError(
            f"the command line no longer composes on the registries' schemas ({line}); "
            "run it again, or remove the schema cache file named above"
        ) from None
    cfg = cfg.copy()
    for group in COMPONENTS:
        cfg[group] = fresh[group]
    return cfg


def _check_description() -> None:
    """Compares the cached description this process composed from with the registries: when they differ, the
    file is rewritten from the registries, said in one line, and the classes rebuilt from the differing options
    are noted stale (a config typed by one is composed again)."""
    registry = registry_schemas()
    fresh, stale = schema_cache.described(registry) or {}, dict(_unchecked)
    _unchecked.clear()
    if fresh == stale:
        return
    changed = sorted(
        (group, name)
        for group in set(stale) | set(fresh)
        for name in set(stale.get(group, {})) | set(fresh.get(group, {}))
        if stale.get(group, {}).get(name) != fresh.get(group, {}).get(name)
    )
    _stale.update(_schemas[group][name] for group, name in changed if name in _schemas.get(group, {}))
    key = schema_cache.source_key()
    schema_cache.save(key, registry)
    shown = ", ".join(f"{group}={name}" for group, name in changed[:3]) + (", ..." if len(changed) > 3 else "")
    schema_cache.report_rebuilt(key, f"does not match the registries ({shown or 'its layout'})")
    _schemas.clear()
    _schemas.update(registry)
    store_schemas(registry)


def _recompose(overrides: list[str]) -> DictConfig:
    """`overrides` composed again on the schemas stored now: through the running Hydra app (its config
    search path, --config-dir included), else as compose_config does."""
    from hydra import compose
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig

    if not GlobalHydra.instance().is_initialized():
        return compose_config(overrides)
    name = HydraConfig.get().job.config_name if HydraConfig.initialized() else "config"
    return compose(config_name=name, overrides=overrides)


def with_registry_types(cfg: DictConfig) -> DictConfig:
    """`cfg` with its env / algo / network nodes typed by the registries' own config classes (a config
    composed from the cached description has look-alike classes): done once a run starts and torch is in."""
    registry = registry_schemas()
    for group, (_, _, name_key) in COMPONENTS.items():
        name = OmegaConf.select(cfg, f"{group}.{name_key}", default=None)
        cls = registry[group].get(name) if isinstance(name, str) else None
        if cls is not None and OmegaConf.get_type(cfg[group]) is not cls:
            plain = OmegaConf.to_container(
                cfg[group], enum_to_str=True
            )  # values only (interpolations kept): a look-alike class does not merge
            cfg[group] = OmegaConf.merge(OmegaConf.structured(cls), plain)
    return cfg


RUN_GROUPS = (
    "env",
    "algo",
    "network",
)  # mode=eval / record take these from the checkpoint's run unless the command line names them


def override_key(override: str) -> str:
    """The key a command-line override sets: `+algo.lr=1` -> algo.lr, `env=catch` -> env."""
    return str(override).split("=", 1)[0].lstrip("+~")


def named_groups(overrides) -> list[str]:
    """The RUN_GROUPS a command line names (experiment=PRESET names all three)."""
    keys = {override_key(o) for o in overrides}
    return [g for g in RUN_GROUPS if g in keys or "experiment" in keys]


def run_name(*, _root_: DictConfig) -> str:
    """conf/config.yaml's `${unified.run_name:}`: ENV_ALGO; for mode=eval / record of a run folder, the env and
    algo it takes from that run (unified.loop.launch.checkpoint_run_config) unless the command line names them."""
    import yaml

    names = {"env": _root_.env.name, "algo": _root_.algo.name}
    source = (
        checkpoint_run_folder(_root_.checkpoint.load)
        if _root_.mode in ("eval", "record") and _root_.checkpoint.load
        else None
    )
    if source is not None and not _root_.resume:
        named = named_groups(OmegaConf.select(_root_, "hydra.overrides.task", default=[]))
        try:
            run = yaml.safe_load((source / "config.yaml").read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError):
            run = None  # the run itself refuses it, in its own line
        for group in names:
            name = (
                run.get(group, {}).get("name") if isinstance(run, dict) and isinstance(run.get(group), dict) else None
            )
            if group not in named and isinstance(name, str):
                names[group] = name
    return f"{names['env']}_{names['algo']}"


_STORED: list = [None]  # the (group, name, class) of every schema store_schemas last put in the ConfigStore


def store_schemas(schemas: dict[str, dict[str, type]] | None = None) -> None:
    """Stores `Config` and every registered component's schema (`schemas`, else component_schemas()) in Hydra's
    ConfigStore (and registers the resolver of the run folder's name); nothing when those very classes are stored
    already (storing turns each into a config, a quarter of an in-process composition's time)."""
    if not OmegaConf.has_resolver("unified.run_name"):
        OmegaConf.register_new_resolver("unified.run_name", run_name)
    schemas = schemas or component_schemas()
    stored = tuple((group, name, cls) for group, options in schemas.items() for name, cls in options.items())
    if stored == _STORED[0]:
        return
    cs = ConfigStore.instance()
    cs.store(name="config_schema", node=Config)
    for group, name, cls in stored:
        cs.store(group=f"schema/{group}", name=name, node=cls)
    cs.store(group="schema/metrics", name="thesis", node=MetricsConfig)
    _STORED[0] = stored


def compose_config(overrides: list[str], return_hydra_config: bool = False, registry_types: bool = True) -> DictConfig:
    """The config `unified-run OVERRIDES` would run, composed in-process (tests, benchmarks); with
    `return_hydra_config`, its `hydra` node too (the run folder's name, hydra.run.dir). `registry_types`:
    typed by the registries' own classes (in-process callers run what they compose), else by whichever
    component_schemas gives (no torch import for a config that is only shown)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    store_schemas(registry_schemas() if registry_types else None)
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose("config", overrides=overrides, return_hydra_config=return_hydra_config)
