"""unified: a Hydra-configured platform for deep RL and imitation learning on TorchRL."""

import logging
import os

# headless MuJoCo rendering unless the user chose a backend; must precede the first mujoco import
os.environ.setdefault("MUJOCO_GL", "egl")

import torchrl  # noqa: E402,F401  (configures its logger at import: quieten it after)

logging.getLogger("torchrl").setLevel(logging.WARNING)  # its INFO lines (storage and spec notices) are noise here

__version__ = "0.1.0"
