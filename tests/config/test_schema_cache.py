"""The schemas' cached description (unified.config.schema_cache): the same dataclasses as the registries', the same
composed configs and error lines, never a stale or tampered description; and the commands that only compose
(`--help`, `--cfg job`, config mistakes) answer without importing torch."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import typing
from enum import Enum
from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from unified.common.errors import UserError
from unified.config import schema_cache, schemas
from unified.config.settings import RANGE
from unified.config.validation import validate

from conftest import compose_config, run_cli_imports, run_main


@pytest.fixture(scope="module")
def registry():
    return schemas.registry_schemas()


@pytest.fixture(scope="module")
def rebuilt(registry):
    return schema_cache.rebuild(json.loads(json.dumps(schema_cache.describe(registry))))


def _hint(hint):
    """A type hint as comparable data: an enum by its name and members."""
    if isinstance(hint, type) and issubclass(hint, Enum):
        return ("enum", hint.__name__, [(m.name, m.value) for m in hint])
    args = typing.get_args(hint)
    return (typing.get_origin(hint), tuple(_hint(a) for a in args)) if args else hint


def _default(f: dataclasses.Field):
    if f.default_factory is not dataclasses.MISSING:
        return ("factory", f.default_factory())
    return ("value", f.default.name if isinstance(f.default, Enum) else f.default)


def test_every_registered_schema_is_rebuilt_field_for_field(registry, rebuilt):
    assert {g: sorted(o) for g, o in rebuilt.items()} == {g: sorted(o) for g, o in registry.items()}
    for group, options in registry.items():
        for name, cls in options.items():
            copy = rebuilt[group][name]
            assert copy.__name__ == cls.__name__
            hints, copy_hints = typing.get_type_hints(cls), typing.get_type_hints(copy)
            fields, copy_fields = dataclasses.fields(cls), dataclasses.fields(copy)
            assert [f.name for f in copy_fields] == [f.name for f in fields]
            for f, c in zip(fields, copy_fields):
                assert _hint(copy_hints[c.name]) == _hint(hints[f.name]), (group, name, f.name)
                assert _default(c) == _default(f), (group, name, f.name)
                assert c.metadata.get(RANGE) == f.metadata.get(RANGE), (group, name, f.name)


def _compose(overrides, options):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    schemas.store_schemas(options)
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=schemas.CONF_DIR, version_base="1.3"):
        return compose("config", overrides=overrides)


OVERRIDES = [
    [f"{group}={name}"] for group in ("env", "algo", "network") for name in sorted(schemas.registry_schemas()[group])
] + [
    ["experiment=thesis_catch_reinforce_lstm_tuned"],
    ["experiment=halfcheetah_sac"],
    ["env=gym", "env.id=Pendulum-v1", "algo=td3"],
]


@pytest.mark.parametrize("overrides", OVERRIDES, ids=" ".join)
def test_a_config_composes_the_same_from_the_description(overrides, registry, rebuilt):
    try:
        assert OmegaConf.to_yaml(_compose(overrides, rebuilt)) == OmegaConf.to_yaml(_compose(overrides, registry))
    finally:
        schemas.store_schemas(registry)


@pytest.mark.parametrize(
    "bad", [["algo.lr=-1"], ["algo=dqn", "algo.eps_start=2"], ["env.num_envs=0"], ["network.hidden=[64,-1]"]]
)
def test_a_bad_value_gets_the_same_line_from_the_description(bad, registry, rebuilt, monkeypatch):
    lines = []
    for options in (registry, rebuilt):
        monkeypatch.setattr(schemas, "_schemas", dict(options))
        with pytest.raises(UserError) as err:
            validate(_compose(bad, options))
        lines.append(str(err.value))
    schemas.store_schemas(registry)
    assert lines[0] == lines[1]


def test_the_cache_key_follows_the_source(tmp_path, monkeypatch):
    package = tmp_path / "unified"
    shutil.copytree(schema_cache.PACKAGE, package, ignore=shutil.ignore_patterns("__pycache__", "conf"))
    monkeypatch.setattr(schema_cache, "PACKAGE", package)
    key = schema_cache.source_key()
    assert schema_cache.source_key() == key
    algo = package / "algorithms" / "ppo.py"
    algo.write_text(algo.read_text() + "\n# an edit\n")
    assert schema_cache.source_key() != key  # an edited component: a new description is written, the old one never read
    (package / "algorithms" / "new_algo.py").write_text("")
    assert len({key, schema_cache.source_key()}) == 2


def test_a_tampered_or_foreign_cache_file_is_never_used(tmp_path, monkeypatch, registry):
    monkeypatch.setenv("UNIFIED_CACHE_DIR", str(tmp_path))
    key = schema_cache.source_key()
    schema_cache.save(key, registry)
    path = schema_cache.cache_path(key)
    assert schema_cache.load(key) is not None
    data = json.loads(path.read_text())
    for tampered in (
        {**data, "key": "another"},
        {
            "key": key,
            "schemas": {
                "algo": {
                    "ppo": {
                        "class": "X",
                        "fields": [
                            {"name": "lr", "type": {"callable": "os.system"}, "default": {"value": 1}, "range": None}
                        ],
                    }
                }
            },
        },
        "not json",
    ):
        path.write_text(tampered if isinstance(tampered, str) else json.dumps(tampered))
        assert schema_cache.load(key) is None
    path.write_bytes(b"\xff\xfe")
    assert schema_cache.load(key) is None


def test_a_schema_the_description_cannot_hold_is_not_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("UNIFIED_CACHE_DIR", str(tmp_path))

    @dataclasses.dataclass
    class Odd:
        pair: tuple[int, str] = (1, "a")

    schema_cache.save("k", {"algo": {"odd": Odd}})
    assert not list(tmp_path.iterdir())


HEAVY = ("torch", "torchrl", "tensordict")


def test_help_cfg_and_config_mistakes_answer_without_torch(tmp_path):
    env = {**os.environ, "UNIFIED_CACHE_DIR": str(tmp_path / "cache")}
    first, heavy = run_cli_imports(
        "--help", cwd=tmp_path, watched=HEAVY, env=env
    )  # the first call after an install or an edit writes the cache
    assert "algo: a2c" in first.stdout and heavy and list((tmp_path / "cache").glob("schemas-*.json"))
    cases = [
        (["--help"], "== Config =="),
        (["env=catch", "algo=dqn", "--help"], "name: catch"),
        (["algo=dqn", "--cfg", "job"], "target_network"),
        (["algo=ppoo"], "unknown algo=ppoo; options: a2c"),
        (["train.frames=-1"], "train.frames=-1 must be positive"),
        (["algo.lr=abc"], "algo.lr=abc"),
        (["algo=dqn", "algo.exploration=nope"], "exploration"),
        (["nokey=1"], "nokey"),
    ]
    for args, expected in cases:
        result, heavy = run_cli_imports(*args, cwd=tmp_path, watched=HEAVY, env=env)
        assert expected in result.stdout + result.stderr, (args, result.stderr)
        assert not heavy, (args, heavy)
    assert not list(tmp_path.glob("outputs"))  # nothing ran


# ---------------------------------------------------------------------------------------------- issue 24: integrity
def _write_signed(key: str, description: dict) -> None:
    """A cache file for `key` holding `description`, with a checksum that matches it (an edit made with care)."""
    path = schema_cache.cache_path(key)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"key": key, "sha256": schema_cache.checksum(key, description), "schemas": description}))


def _field(description: dict, group: str, option: str, name: str) -> dict:
    return next(f for f in description[group][option]["fields"] if f["name"] == name)


def test_the_checksum_tells_an_intact_file_from_a_damaged_one(tmp_path, monkeypatch, registry):
    monkeypatch.setenv("UNIFIED_CACHE_DIR", str(tmp_path))
    key = schema_cache.source_key()
    assert schema_cache.read(key) == (None, None, False)  # no file: nothing to say
    schema_cache.save(key, registry)
    path = schema_cache.cache_path(key)
    cached, description, damaged = schema_cache.read(key)
    assert cached is not None and description == schema_cache.described(registry) and not damaged
    data = json.loads(path.read_text())
    _field(data["schemas"], "algo", "ppo", "lr")["default"] = {"value": 0.5}  # edited, checksum left as it was
    path.write_text(json.dumps(data))
    assert schema_cache.read(key) == (None, None, True)
    del data["sha256"]
    path.write_text(json.dumps(data))
    assert schema_cache.read(key) == (None, None, True)
    path.write_text(json.dumps(data)[:-10])  # cut short
    assert schema_cache.read(key) == (None, None, True)


def test_cfg_job_rebuilds_a_damaged_cache_in_one_line(tmp_path, registry):
    """`--cfg job` never imports the registries: the checksum is what keeps an edited default out of what it shows."""
    cache = tmp_path / "cache"
    env = {**os.environ, "UNIFIED_CACHE_DIR": str(cache)}
    os.environ["UNIFIED_CACHE_DIR"], saved = str(cache), os.environ["UNIFIED_CACHE_DIR"]
    try:
        key = schema_cache.source_key()
        description = schema_cache.described(registry)
        _field(description, "algo", "ppo", "lr")["default"] = {"value": 0.5}
        path = schema_cache.cache_path(key)
        path.parent.mkdir(parents=True)
        path.write_text(json.dumps({"key": key, "sha256": "0" * 64, "schemas": description}))
        real_lr = registry["algo"]["ppo"]().lr
        result, heavy = run_cli_imports("algo=ppo", "--cfg", "job", cwd=tmp_path, watched=HEAVY, env=env)
        assert f"  lr: {real_lr}\n" in result.stdout and "lr: 0.5" not in result.stdout, result.stdout
        lines = [line for line in result.stderr.splitlines() if line.strip() and not line.startswith("IMPORTED:")]
        assert lines == [f"unified: the schema cache {path} was damaged or edited; rebuilt it"], result.stderr
        cached, fresh, damaged = schema_cache.read(key)  # rewritten whole
        assert not damaged and fresh == schema_cache.described(registry)
        again, heavy = run_cli_imports("algo=ppo", "--cfg", "job", cwd=tmp_path, watched=HEAVY, env=env)
        assert again.stdout == result.stdout and "schema cache" not in again.stderr and not heavy
    finally:
        os.environ["UNIFIED_CACHE_DIR"] = saved
    assert not list(tmp_path.glob("outputs"))


@pytest.fixture
def forged(tmp_path, monkeypatch, registry):
    """forge(edit): this process composes from a cache file whose description `edit` changed and re-signed (what a
    cache file that passes its checksum but not the registries looks like), as `unified-run` would after reading it."""
    monkeypatch.setenv("UNIFIED_CACHE_DIR", str(tmp_path / "cache"))

    def forge(edit) -> Path:
        key = schema_cache.source_key()
        description = schema_cache.described(registry)
        edit(description["algo"]["ppo"])
        _write_signed(key, description)
        cached, read_back, damaged = schema_cache.read(key)
        assert cached is not None and not damaged
        monkeypatch.setattr(schemas, "_schemas", dict(cached))
        monkeypatch.setattr(schemas, "_unchecked", dict(read_back))
        schemas.store_schemas(cached)
        return schema_cache.cache_path(key)

    yield forge
    schemas.store_schemas(registry)


RUN = ["env=cartpole", "env.num_envs=2", "algo.steps_per_batch=16", "train.frames=32", "eval.every=0", "progress=none"]


def _notice(path: Path) -> str:
    return f"unified: the schema cache {path} does not match the registries (algo=ppo); rebuilt it"


def test_an_edited_default_in_the_cache_is_not_what_the_run_trains_with(forged, tmp_path, registry):
    path = forged(lambda ppo: next(f for f in ppo["fields"] if f["name"] == "lr").update(default={"value": 0.5}))
    result = run_main(*RUN, "hydra.run.dir=run", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stderr.strip().splitlines() == [_notice(path)]
    real_lr = registry["algo"]["ppo"]().lr
    assert yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())["algo"]["lr"] == real_lr != 0.5
    cached, fresh, damaged = schema_cache.read(schema_cache.source_key())
    assert fresh == schema_cache.described(registry)  # the file rewritten from the registries


def test_a_widened_range_in_the_cache_does_not_let_a_bad_value_through(forged, tmp_path):
    path = forged(lambda ppo: next(f for f in ppo["fields"] if f["name"] == "lr").update(range=None))
    result = run_main(*RUN, "algo.lr=-1", "hydra.run.dir=runs/x", cwd=tmp_path)
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert lines[0] == _notice(path) and len(lines) == 2, result.stderr
    assert lines[1].startswith("unified-run: error: algo.lr=-1.0 must be positive (> 0)"), lines
    assert not list(tmp_path.glob("runs")), "a refused run left a folder"


def test_an_extra_field_in_the_cache_is_rebuilt_and_the_run_goes_on(forged, tmp_path):
    extra = {"name": "bogus", "type": "int", "default": {"value": 1}, "range": None}
    path = forged(lambda ppo: ppo["fields"].append(extra))
    result = run_main(*RUN, "hydra.run.dir=run", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert result.stderr.strip().splitlines() == [_notice(path)]
    assert "bogus" not in (tmp_path / "run" / "config.yaml").read_text()


def test_a_cache_that_matches_the_registries_is_checked_in_silence(forged, tmp_path, capsys):
    path = forged(lambda ppo: None)
    before = path.read_bytes()
    cfg = compose_config(["algo=ppo"])
    assert schemas.check_cached_description(cfg, ["algo=ppo"]) is cfg
    assert not capsys.readouterr().err and path.read_bytes() == before and not schemas._unchecked


def test_every_seed_of_a_sweeps_trial_gets_the_registrys_default(forged, tmp_path, registry):
    """A trial's config is composed once and copied per seed: the second seed's copy is composed again too."""
    path = forged(lambda ppo: next(f for f in ppo["fields"] if f["name"] == "lr").update(default={"value": 0.5}))
    result = run_main("-m", *RUN, "trial.seeds=2", "hydra.sweep.dir=sweep", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert [line for line in result.stderr.splitlines() if "schema cache" in line] == [_notice(path)]
    runs = sorted((tmp_path / "sweep").rglob("config.yaml"))
    written = [yaml.safe_load(p.read_text()) for p in runs]
    real_lr = registry["algo"]["ppo"]().lr
    assert [(c["seed"], c["algo"]["lr"]) for c in written] == [(0, real_lr), (1, real_lr)]
