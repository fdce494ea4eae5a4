"""Stopping a process on SIGINT / SIGTERM (standard library only: the router imports it without the
message layer and numpy)."""

from __future__ import annotations

import signal
import threading


def stop_on_signals() -> threading.Event:
    """A threading.Event set by SIGINT or SIGTERM (call from the main thread)."""
    stop = threading.Event()

    def handler(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop
