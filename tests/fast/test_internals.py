"""unified.fast's version gate: under versions of torch, torchrl or tensordict other than those its internals were
tested on, the fast paths turn themselves off with one warning line and the run takes TorchRL's stock path."""

from __future__ import annotations

import warnings

import pytest
from torchrl.objectives import SACLoss

from unified.fast import internals

from conftest import TINY, compose_config


@pytest.fixture
def fresh_warnings(monkeypatch):
    monkeypatch.setattr(internals, "_WARNED", [])


def test_the_tested_versions_are_the_installed_ones():
    """The pins of pyproject.toml and the versions the internals list was checked on agree: this suite runs the
    fast paths."""
    assert internals.fast_paths_supported()
    installed = internals.installed_versions()
    assert {name: internals._base(v) for name, v in installed.items()} == internals.TESTED


def test_another_torchrl_turns_the_fast_paths_off_with_one_warning(fresh_warnings):
    versions = {**internals.TESTED, "torchrl": "0.15.0"}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert not internals.fast_paths_supported(versions)
        assert not internals.fast_paths_supported(versions)  # warned once per process
    lines = [str(w.message) for w in caught]
    assert len(lines) == 1 and "\n" not in lines[0] and "torchrl 0.15.0" in lines[0] and "stock" in lines[0]
    assert internals.fast_paths_supported(
        {**internals.TESTED, "torch": "2.13.0+cpu"}
    )  # a local build tag is the same version


def test_a_run_under_another_version_builds_torchrl_stock_modules(tmp_path, monkeypatch, fresh_warnings):
    from unified.loop.experiment import Experiment

    monkeypatch.setattr(
        internals, "installed_versions", lambda libraries=(): {**internals.TESTED, "tensordict": "0.15.1"}
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        experiment = Experiment(compose_config(["experiment=pendulum_sac", *TINY, "fast=true"]), tmp_path)
    assert not experiment.fast and experiment.fast_paths == [] and type(experiment.algo.loss) is SACLoss
    assert experiment.algo.collect_policy is experiment.algo.actor
    assert any("tensordict 0.15.1" in str(w.message) for w in caught)


def test_every_entry_names_a_tested_library_and_files_that_exist():
    from conftest import ROOT

    for entry in internals.INTERNALS:
        assert entry.library in internals.TESTED, entry
        assert entry.used_in and all((ROOT / path).is_file() for path in entry.used_in), entry
        assert entry.why and entry.owner, entry
