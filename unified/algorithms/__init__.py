"""Algorithms, one file each; importing this package registers them all."""

from unified.algorithms.base import ALGORITHMS, AlgoConfig, Algorithm
from unified.algorithms import dqn, ppo  # noqa: F401  (registers each algorithm)

__all__ = ["ALGORITHMS", "AlgoConfig", "Algorithm"]
