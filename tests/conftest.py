"""Shared fixtures: compose a config as `unified-run` would, and run it in a temporary folder."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

# the schemas' cache (unified.config.schema_cache) of the suite's runs goes to a folder of its own,
# not the user's ~/.cache
os.environ.setdefault("UNIFIED_CACHE_DIR", str(Path(tempfile.gettempdir()) / f"unified-test-cache-{os.getuid()}"))

from unified.config.schemas import compose_config as _compose_config  # noqa: E402
from unified.config.settings import CONF_DIR as CONF  # noqa: E402, F401  (the tests import it from here)

ROOT = Path(__file__).resolve().parent.parent
UNIFIED_RUN = str(Path(sys.executable).parent / "unified-run")

# Tiny budgets for end-to-end tests: a few batches, small windows, quick evaluations.
TINY = [
    "train.frames=512",
    "metrics.window=16",
    "eval.every=256",
    "eval.steps=50",
    "checkpoint.every=256",
    "progress=none",
]

# `pytest --fast=false`: every config the tests compose or run gets fast=false (TorchRL's own modules
# instead of unified's hand-written fast paths), so the whole suite checks both paths.
SWITCHES: list[str] = []


def pytest_addoption(parser):
    parser.addoption(
        "--fast",
        choices=["true", "false"],
        default="true",
        help="compose every test config with fast=true (default) or fast=false",
    )


def pytest_configure(config):
    SWITCHES[:] = [] if config.getoption("--fast") == "true" else ["fast=false"]


def with_switches(overrides) -> list[str]:
    """The overrides with the suite's switches (--fast) after them, unless a test sets that key itself. A resume
    gets them too: they repeat what the suite's run was started with, which resume=true then accepts."""
    overrides = list(overrides)
    given = {o.split("=", 1)[0].lstrip("+~") for o in overrides}
    switches = [s for s in SWITCHES if s.split("=", 1)[0] not in given]
    flags = next(
        (i for i, o in enumerate(overrides) if str(o).startswith("-")), len(overrides)
    )  # before --cfg job etc.
    return [*overrides[:flags], *switches, *overrides[flags:]]


def compose_config(overrides: list[str]):
    """The config `unified-run OVERRIDES` would run (unified.config.schemas.compose_config), with the suite's
    switches."""
    return _compose_config(with_switches(overrides))


def build_agent(algo_cls, *args, fast: bool):
    """An algorithm built as the experiment builds it: TorchRL's stock modules, then with `fast` unified.fast's
    stand-ins swapped in (unified.fast.accelerate)."""
    from unified.fast import accelerate

    agent = algo_cls(*args)
    if fast:
        accelerate(agent)
    return agent


def load_script(name: str):
    """scripts/<name>.py as a module (the scripts are not a package)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def run_config(overrides: list[str], run_dir: Path) -> dict:
    """Composes and runs an experiment in-process (no CLI); returns its summary."""
    from unified.loop.launch import run_experiment

    return run_experiment(compose_config(overrides), run_dir, overrides=with_switches(overrides))


def run_cli(*args: str, cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    return subprocess.run(
        [UNIFIED_RUN, *with_switches(args)], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env
    )


def run_main(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """`unified-run ARGS` in this process: the CLI's own main() (Hydra, the one-line errors, the exit
    status), without a new interpreter's seconds of imports. run_cli is the real process. Hydra's
    logging set-up is left out: its dictConfig would close the test runner's own log handlers."""
    import contextlib
    import io

    from unified import cli

    out, err, code = io.StringIO(), io.StringIO(), 0
    argv, here = sys.argv, os.getcwd()
    sys.argv = ["unified-run", *with_switches(args), "hydra/job_logging=none", "hydra/hydra_logging=none"]
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            cli.main()
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
    finally:
        sys.argv = argv
        os.chdir(here)
    return subprocess.CompletedProcess(["unified-run", *args], code, out.getvalue(), err.getvalue())


# `unified-run ARGS` in a fresh interpreter that then names which of the modules given first it imported
_IMPORTS_PROBE = """
import sys
from unified import cli
watched, sys.argv = sys.argv[1].split(","), ["unified-run", *sys.argv[2:]]
try:
    cli.main()
except SystemExit:
    pass
print("IMPORTED:", ",".join(m for m in watched if m in sys.modules), file=sys.stderr)
"""


def run_cli_imports(
    *args: str, cwd: Path, watched: tuple[str, ...], env: dict | None = None
) -> tuple[subprocess.CompletedProcess, set[str]]:
    """`unified-run ARGS` as a new process would run it, and which of the `watched` modules it imported."""
    result = subprocess.run(
        [sys.executable, "-c", _IMPORTS_PROBE, ",".join(watched), *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    imported = result.stderr.rsplit("IMPORTED:", 1)[1].strip() if "IMPORTED:" in result.stderr else "?"
    return result, set(filter(None, imported.split(",")))


def step_envs(env, *actions: int):
    """One step of every env of a native batched env with these actions: (reward, terminated,
    truncated, observation) of the step, each without the trailing singleton dim."""
    import torch
    from tensordict import TensorDict

    out = env.step(TensorDict({"action": torch.tensor(actions)}, batch_size=env.batch_size))["next"]
    return out["reward"].squeeze(-1), out["terminated"].squeeze(-1), out["truncated"].squeeze(-1), out["observation"]


@pytest.fixture
def tiny():
    return list(TINY)


TIMING = {"seconds", "fps"}  # the only columns of a run's CSVs that may differ between a resumed run and another


def outputs(run_dir: Path) -> dict:
    """What a finished run wrote that an exact resume must reproduce: its CSVs without the timing columns, its final
    weights and summary figures (tests/loop/test_resume.py, tests/cli/test_cli.py)."""
    import csv
    import json

    import torch

    from unified.loop import checkpoint as ckpt

    def rows(name):
        with open(run_dir / name, newline="") as fh:
            return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(fh)]

    state = torch.load(ckpt.find_checkpoint(run_dir) / "state.pt", weights_only=True)
    summary = json.loads((run_dir / "summary.json").read_text())
    return {
        "metrics": rows("metrics.csv"),
        "eval": rows("eval.csv"),
        "updates": rows("updates.csv"),
        "weights": state["algorithm"]["modules"],
        "frames": summary["frames"],
        "windows": summary["windows"],
        "max_reward": summary["max_reward"],
        "steps_to_max": summary["steps_to_max"],
    }


def nan_on_third_ppo_update(monkeypatch) -> list:
    """PPO's third update (frames 128 to 192 of 4 envs x 16 steps) logs a nan loss and learns a nan weight; returns
    the list that counts the updates made."""
    import math

    import torch

    from unified.algorithms.ppo import PPO

    updates, real_update = [], PPO.update

    def update(self, batch, replay_buffer=None):
        scalars = real_update(self, batch, replay_buffer)
        updates.append(1)
        if len(updates) == 3:
            scalars["loss_critic"] = math.nan
            with torch.no_grad():
                next(self.critic.parameters()).view(-1)[0] = math.nan
        return scalars

    monkeypatch.setattr(PPO, "update", update)
    return updates
