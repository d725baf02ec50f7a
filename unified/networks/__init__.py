"""Networks chosen by config (`network=auto|mlp|cnn|lstm`), sized from the env's specs; importing this
package imports every module in it, and those that register a kind (NETWORKS.register) add it."""

import importlib
import pkgutil

from unified.networks.base import (
    NETWORKS,
    Network,
    NetworkConfig,
    activation_class,
    build_network,
    build_trunk,
    is_recurrent,
)

for _module in pkgutil.iter_modules(__path__):  # a module that registers nothing (base, heads, critics) is fine
    importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["NETWORKS", "Network", "NetworkConfig", "activation_class", "build_network", "build_trunk", "is_recurrent"]
