"""The project's simulated ArduSub (sim.emulator behind sim.loop) in the test process, on a thread,
sending to a companion-side ``udpin`` port of 127.0.0.1: the vehicle of the in-process MAVLink
integration tests (docs/testing.md)."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from protocol.mavlink import link as ml_link
from protocol.messages import VelocitySemantics
from protocol.scenario import CurrentSpec
from sim.currents import make_current
from sim.emulator import ArduSub
from sim.loop import MavlinkVehicle, SimLoop
from sim.physics import BodyState, ObstacleMap
from sim.world import World


@contextmanager
def simulated_vehicle(port: int,
                      signing_key: bytes | None = None) -> Iterator[tuple[MavlinkVehicle, SimLoop, Any]]:
    """A 30 x 30 m open map, the vehicle at (10, 10) m and 2 m deep, still water, its loop at 50 Hz
    sending to 127.0.0.1:``port`` (signed with ``signing_key`` when given); yields the vehicle, the
    loop and its connection, and stops the loop's thread (and checks that it ended) after."""
    world = World(grid=ObstacleMap(np.zeros((30, 30), dtype=bool)), state=BodyState.at((10.0, 10.0)),
                  current=make_current(CurrentSpec(), 2), tau=0.3, max_speed=2.0, depth=2.0,
                  semantics=VelocitySemantics.WATER_RELATIVE)
    conn = ml_link.connect(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1,
                           signing_key=signing_key)
    vehicle = MavlinkVehicle(conn, ArduSub(world), signed=signing_key is not None)
    loop = SimLoop(vehicle, rate_hz=50.0)
    stop = threading.Event()
    th = threading.Thread(target=loop.run, args=(stop,), daemon=True)
    th.start()
    try:
        yield vehicle, loop, conn
    finally:
        stop.set()
        th.join(timeout=5.0)
        conn.close()
    assert not th.is_alive()
