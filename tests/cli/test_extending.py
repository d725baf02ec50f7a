"""docs/extending.md's recipes, as written there: a copy of the package gets the toy env, network and
algorithm the page shows (each block introduced by its file name), and the platform runs them with
no other edit (discovery, schemas, checks, training, checkpoints, replays)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import unified
from unified.config.settings import CONF_DIR

from conftest import ROOT

DOC = ROOT / "docs" / "extending.md"
BLOCK = re.compile(r"^`([\w/.]+\.(?:py|yaml))`:\n\n```(?:python|yaml)\n(.*?)^```", re.MULTILINE | re.DOTALL)

# run in the copy: the new components are registered and usable, then trained, evaluated and replayed
SCRIPT = r"""
import json, sys
from pathlib import Path
import unified
from unified.algorithms import ALGORITHMS
from unified.algorithms.base import accepted_networks, support_table
from unified.envs import ENVS
from unified.networks import NETWORKS
assert Path(unified.__file__).resolve().is_relative_to(Path.cwd().resolve()), unified.__file__
assert "corridor" in ENVS and "linear" in NETWORKS and "pg" in ALGORITHMS
assert "linear" in accepted_networks(ALGORITHMS["pg"].target)
assert "lstm" not in accepted_networks(ALGORITHMS["pg"].target)
assert "`pg`" in support_table() and "linear" in support_table()
import torch
from torchrl.envs.utils import check_env_specs
from unified.envs import make_env
from unified.config.schemas import compose_config
check_env_specs(make_env(compose_config(["env=corridor", "algo=pg", "network=linear"]).env, 3, torch.device("cpu"), 0))
from unified import cli
sys.argv = ["unified-run", *sys.argv[1:]]
cli.main()
"""


def recipe_files() -> dict[str, str]:
    return {path: body for path, body in BLOCK.findall(DOC.read_text())}


def test_the_page_shows_one_env_one_network_and_one_algorithm():
    files = recipe_files()
    assert {p.split("/")[1] for p in files if p.endswith(".py")} == {"envs", "networks", "algorithms"}
    assert {p.split("/")[1] for p in files if p.endswith(".yaml")} == {"env", "network", "algo"}


@pytest.fixture(scope="module")
def copy(tmp_path_factory) -> Path:
    """The package and its conf/ copied as they lie (CONF_DIR beside the package), plus the recipes' files."""
    root = tmp_path_factory.mktemp("extended")
    ignore = shutil.ignore_patterns("__pycache__")
    shutil.copytree(Path(unified.__file__).parent, root / "unified", ignore=ignore)
    shutil.copytree(CONF_DIR, root / "conf", ignore=ignore)
    for path, body in recipe_files().items():
        target = root / path
        assert not target.exists(), f"{path} would replace a file of the package"
        target.write_text(body)
    return root


def run_in(copy: Path, *args: str, code: str = SCRIPT) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run(
        [sys.executable, "-c", code, *args], cwd=copy, capture_output=True, text=True, timeout=600, env=env
    )


def test_the_recipes_train_evaluate_and_replay(copy):
    run = copy / "runs" / "corridor"
    args = [
        "env=corridor",
        "network=linear",
        "algo=pg",
        "train.frames=1024",
        "algo.steps_per_batch=16",
        "metrics.window=16",
        "eval.every=512",
        "eval.steps=32",
        "checkpoint.every=512",
        "progress=none",
        f"hydra.run.dir={run}",
    ]
    trained = run_in(copy, *args)
    assert trained.returncode == 0, trained.stderr[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["frames"] == 1024 and summary["windows"] > 0 and summary["eval"]["evaluations"] >= 2

    resumed = run_in(copy, "resume=true", "train.frames=1536", f"hydra.run.dir={run}")  # sim_state: an exact resume
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "fresh episodes" not in resumed.stderr
    assert json.loads((run / "summary.json").read_text())["frames"] == 1536

    refused = run_in(copy, "env=corridor", "network=lstm", "algo=pg", f"hydra.run.dir={copy / 'runs' / 'refused'}")
    assert refused.returncode == 2 and "network=" in refused.stderr and "linear" in refused.stderr.splitlines()[-1]

    replay = run_in(
        copy,
        str(run),
        f"out={copy / 'replay.rrd'}",
        "max_steps=40",
        code="import sys; from unified.replay.cli import main; main(sys.argv[1:])",
    )
    assert replay.returncode == 0, replay.stderr[-3000:]
    assert (copy / "replay.rrd").stat().st_size > 0
