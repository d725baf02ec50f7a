"""unified: a Hydra-configured platform for deep RL and imitation learning on TorchRL."""

from unified import speedups as _speedups

_speedups.apply()

__version__ = "0.1.0"
