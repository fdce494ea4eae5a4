"""Loopback ports for the tools, the tests and the benchmarks."""

from __future__ import annotations

import socket


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    """A port on 127.0.0.1 that was free a moment ago (``kind``: ``socket.SOCK_STREAM`` for TCP,
    ``socket.SOCK_DGRAM`` for UDP); the caller binds it soon, as another process may take it."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
