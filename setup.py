"""Ships the repo's top-level conf/ inside the package as unified/conf (everything else is in pyproject.toml).

conf/ stays the one source of truth in the repo; a wheel (and so `pip install .`) gets a copy of it at
unified/conf, where unified.config.settings.CONF_DIR looks first. An editable install copies nothing: CONF_DIR
falls back to the repo's conf/ beside the package. MANIFEST.in puts conf/ in the sdist, so a wheel
built from the sdist (`python -m build`) gets it too.
"""

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

CONF = Path(__file__).resolve().parent / "conf"


class build_py_with_conf(build_py):
    """build_py, then conf/**/*.yaml copied into the build's unified/conf."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):  # editable: CONF_DIR reads the repo's conf/ itself
            return
        if not (CONF / "config.yaml").is_file():
            raise FileNotFoundError(f"{CONF}/config.yaml: the yaml tree the package ships is missing")
        target = Path(self.build_lib) / "unified" / "conf"
        shutil.rmtree(target, ignore_errors=True)  # a stale build/ must not keep a deleted yaml
        for src in sorted(CONF.rglob("*.yaml")):
            dst = target / src.relative_to(CONF)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst)

    def get_outputs(self, include_bytecode=True):
        outputs = super().get_outputs(include_bytecode)
        if getattr(self, "editable_mode", False):
            return outputs
        target = Path(self.build_lib) / "unified" / "conf"
        return outputs + [str(target / p.relative_to(CONF)) for p in sorted(CONF.rglob("*.yaml"))]


setup(cmdclass={"build_py": build_py_with_conf})
