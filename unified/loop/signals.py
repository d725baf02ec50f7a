"""Stopping a run cleanly: SIGINT and SIGTERM are noted and acted on at the next batch boundary."""

from __future__ import annotations

import signal
import threading
from typing import Optional


class StopSignals:
    """While entered, SIGINT and SIGTERM set `received` (the loop then checkpoints and stops); a second
    one stops at once (KeyboardInterrupt). Only the main thread may install handlers: elsewhere (a sweep
    launcher's worker thread) Python's own handlers stay."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.received: Optional[int] = None
        self._previous: dict = {}

    def _on_signal(self, signum, frame) -> None:
        if self.received is not None:
            raise KeyboardInterrupt
        self.received = signum

    def __enter__(self) -> "StopSignals":
        self.received = None
        if threading.current_thread() is threading.main_thread():
            self._previous = {sig: signal.signal(sig, self._on_signal) for sig in self.SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}
