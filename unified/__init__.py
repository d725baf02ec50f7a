"""unified: a Hydra-configured platform for deep RL and imitation learning on TorchRL."""

import os

# headless MuJoCo rendering unless the user chose a backend; must precede the first mujoco import
os.environ.setdefault("MUJOCO_GL", "egl")
# torchrl sets its logger's level from this when it is first imported:
# its INFO lines (storage and spec notices) are noise here
os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

__version__ = "0.1.0"

__all__ = ["run", "load", "compose"]


def __getattr__(name: str):
    # unified.run / load / compose (unified/api.py), imported on first use so that `import unified` stays light
    if name in __all__:
        from unified import api

        return getattr(api, name)
    raise AttributeError(f"module 'unified' has no attribute {name!r}")
