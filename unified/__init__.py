"""unified: a Hydra-configured platform for deep RL and imitation learning on TorchRL."""

import logging

from unified import speedups as _speedups

logging.getLogger("torchrl").setLevel(logging.WARNING)  # its INFO lines (spec checks) are noise here

_speedups.apply()

__version__ = "0.1.0"
