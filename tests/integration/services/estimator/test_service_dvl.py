"""The estimator takes its through-water velocity from the DVL client's water track (Dvl on
uuv/{v}/dvl) when it has one, and the thrust model otherwise; its status says which.

The estimator runs as a process against an in-process Zenoh peer on a free loopback port; the
test publishes NavState at 20 Hz (over-ground velocity = water velocity + current, heading east,
neutral thrusters) and the DVL's water track at the A50's 2 Hz in the DVL's frame.
"""

from __future__ import annotations

import math
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from bench.support.harness import query_status, wait_for
from deploy import procs
from protocol import keys
from protocol.bus import subscribe_decoded
from protocol.codec import encode
from protocol.messages import CurrentEstimate, Dvl, NavState
from tests.support.peer import listening_peer

pytestmark = pytest.mark.process

ROOT = Path(__file__).resolve().parents[4]
VEHICLE = "dvlest"
CURRENT = (0.3, -0.4)  # [m/s] NED
WATER = (0.2, 0.5)  # [m/s] NED, the vehicle's velocity through the water
YAW = math.pi / 2  # heading east: the DVL's x is east, its y south


@pytest.fixture()
def peer() -> Iterator[tuple[zenoh.Session, str]]:
    with listening_peer() as p:
        yield p


def test_water_track_first_thrust_model_otherwise(peer: tuple[zenoh.Session, str], tmp_path: Path) -> None:
    session, endpoint = peer
    log = open(tmp_path / "estimator.log", "wb")
    proc = subprocess.Popen([sys.executable, "-m", "services.estimator", "--mode", "peer", "--connect",
                             endpoint, "--vehicle", VEHICLE, "--rate", "10"],
                            cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    lock = threading.Lock()
    estimates: list[CurrentEstimate] = []
    sub = subscribe_decoded(session, keys.current(VEHICLE), CurrentEstimate, estimates.append, lock=lock)
    nav_pub = session.declare_publisher(keys.nav(VEHICLE))
    dvl_pub = session.declare_publisher(keys.dvl(VEHICLE))
    stop, dvl_on = threading.Event(), threading.Event()
    dvl_on.set()

    def feed() -> None:
        k = 0
        while not stop.wait(0.05) and k < 3000:
            k += 1
            now = time.time()
            nav_pub.put(encode(NavState(stamp=now, position=(0.0, 0.0, 2.0),
                                        velocity=(WATER[0] + CURRENT[0], WATER[1] + CURRENT[1], 0.0),
                                        attitude=(0.0, 0.0, YAW), armed=True, mode="GUIDED",
                                        motor_pwm=(1500,) * 6)))
            if k % 10 == 0 and dvl_on.is_set():  # 2 Hz, as the A50 water-tracks
                body = (WATER[1], -WATER[0], 0.0)
                dvl_pub.put(encode(Dvl(stamp=now, tracking="water", valid=True, water_velocity=body,
                                       altitude=20.0, fom=0.01, dt=0.5)))

    def status() -> dict | None:  # type: ignore[type-arg]
        st = query_status(session, VEHICLE, "estimator", timeout=2.0)
        return None if st is None else st.details

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    try:
        wait_for(lambda: next((e for e in reversed(estimates) if e.valid and e.source == "dvl"
                               and math.dist(e.velocity, CURRENT) < 0.03 and max(e.sigma) < 0.1), None),
                 30.0, "a settled estimate from the water track within 0.03 m/s of the current")
        st = wait_for(lambda: (s := status()) is not None and s["water_velocity_from"] == "dvl_water_track"
                      and s, 10.0, "the estimator's status naming the water track")
        assert st["dvl_water_track"]["reports"] > 0 and st["dvl_water_track"]["invalid"] == 0
        assert st["water_velocity_sources"]["dvl_water_track"] > 0

        # the DVL stops water-tracking: within 1.5 s the thrust model takes over, the status says so
        dvl_on.clear()
        wait_for(lambda: (s := status()) is not None and s["water_velocity_from"] == "thrust_model", 10.0,
                 "the thrust model as the source")
        wait_for(lambda: estimates and estimates[-1].source == "thrust_model", 10.0,
                 "estimates from the thrust model")
    finally:
        stop.set()
        feeder.join(timeout=5)
        sub.undeclare()
        procs.stop(proc, 10.0)
        log.close()
