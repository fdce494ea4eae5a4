"""A Zenoh peer of the test process listening on a free loopback port (multicast scouting off),
for the integration tests that start one service as a process and talk to it directly (no router)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager

import zenoh

from protocol.net import free_port


@contextmanager
def listening_peer() -> Iterator[tuple[zenoh.Session, str]]:
    """The open session and its endpoint (``tcp/127.0.0.1:PORT``, for ``--connect``); closed after."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf) as session:
        yield session, endpoint
