"""Install anywhere: the wheel ships conf/ inside the package (setup.py's build_py copies the repo's
top-level conf/ to unified/conf), and CONF_DIR finds it there. scripts/check_wheel.sh (CI) goes further:
a fresh venv, the wheel installed into it, and the four console scripts run from a temporary folder."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from unified.config.settings import CONF_DIR

from conftest import ROOT  # noqa: E402

BUILD_INPUTS = ["pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "conf", "unified"]  # what a build reads


def repo_yaml() -> set[str]:
    return {p.relative_to(ROOT / "conf").as_posix() for p in (ROOT / "conf").rglob("*.yaml")}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel, built from a copy of the build's inputs (a build in the repo would leave build/ there)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    for name in BUILD_INPUTS:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            src.mkdir(exist_ok=True)
            shutil.copy2(path, src / name)
    built = subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(src),
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp / "dist"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert built.returncode == 0, built.stderr[-3000:]
    (found,) = (tmp / "dist").glob("unified-*.whl")
    return found


def test_conf_dir_holds_config_yaml():
    conf = Path(CONF_DIR)
    assert (conf / "config.yaml").is_file(), CONF_DIR
    assert conf in (
        ROOT / "unified" / "conf",
        ROOT / "conf",
    )  # the package's own conf/ (a wheel) or the repo's (editable)


def test_the_wheel_ships_every_yaml_of_conf_and_nothing_stray(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert "unified/conf/config.yaml" in names
    shipped = {n.removeprefix("unified/conf/") for n in names if n.startswith("unified/conf/")}
    assert shipped == repo_yaml()
    assert {n.split("/")[0] for n in names} == {"unified", wheel.name.split("-py3")[0] + ".dist-info"}
    assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]


def test_an_unpacked_wheel_reads_its_own_conf(wheel, tmp_path):
    """Installed (here: unpacked) the package's conf/ is the one used, with no repo beside it."""
    zipfile.ZipFile(wheel).extractall(tmp_path)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    code = "import unified, unified.config.settings as c; print(unified.__file__); print(c.CONF_DIR)"
    shown = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env
    )
    assert shown.returncode == 0, shown.stderr[-3000:]
    module, conf = shown.stdout.strip().splitlines()[-2:]
    assert Path(module).resolve() == (tmp_path / "unified" / "__init__.py").resolve()
    assert Path(conf) == (tmp_path / "unified" / "conf").resolve()
    assert {p.relative_to(conf).as_posix() for p in Path(conf).rglob("*.yaml")} == repo_yaml()
