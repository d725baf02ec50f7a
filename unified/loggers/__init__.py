"""Loggers: CSV always, Rerun on request."""

from unified.loggers.base import Logger
from unified.loggers.csv import CSVLogger

__all__ = ["Logger", "CSVLogger"]
