"""Loopback ports for the tools, the tests and the benchmarks."""

from __future__ import annotations

import socket


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    """A port on 127.0.0.1 that was free a moment ago (``kind``: ``socket.SOCK_STREAM`` for TCP,
    ``socket.SOCK_DGRAM`` for UDP); the caller binds it soon, as another process may take it."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def port_free(port: int) -> bool:
    """Whether a TCP listener could bind 127.0.0.1:``port`` now, as the router will (SO_REUSEADDR: the
    closed connections of an earlier router in TIME_WAIT do not count, a listening socket does)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True
