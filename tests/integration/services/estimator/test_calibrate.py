"""services/estimator/calibrate.py's Link against the real simulated ArduSub (sim.loop, sim.emulator)
over UDP on 127.0.0.1: the vehicle found, telemetry asked for, a parameter read, GUIDED, armed, a
velocity flown and disarmed, all through the session (protocol.vehicle_session)."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import pytest

from protocol.mavlink import link as ml_link
from protocol.net import free_port
from services.estimator import calibrate
from tests.support.sim_vehicle import simulated_vehicle

mav2 = ml_link.mav2


@pytest.fixture
def link() -> Iterator[calibrate.Link]:
    port = free_port(socket.SOCK_DGRAM)
    lk = calibrate.Link(f"udpin:127.0.0.1:{port}")
    lk.conn = ml_link.connect(lk.url, source_system=ml_link.GCS_SYSTEM,  # bound before the vehicle sends
                              source_component=ml_link.GCS_COMPONENT)
    try:
        with simulated_vehicle(port):
            yield lk
    finally:
        lk.close()


def test_the_link_flies_the_simulated_vehicle_through_the_session(link: calibrate.Link) -> None:
    assert link.open(timeout=10.0) is link and link.target == 1
    assert link.request(mav2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20.0) == mav2.MAV_RESULT_ACCEPTED
    assert link.request(mav2.MAVLINK_MSG_ID_ATTITUDE, 20.0) == mav2.MAV_RESULT_ACCEPTED
    assert link.get_param("FS_GCS_ENABLE") == 2.0 and link.get_param("NO_SUCH_PARAM", timeout=0.5) is None
    samples: list[tuple[float, float, float]] = []
    link.on_sample = lambda lk: samples.append(lk.velocity)  # type: ignore[arg-type]
    link.guided_and_arm(timeout=10.0)
    link.fly((0.5, 0.0, 0.0), 2.0, rate_hz=20.0)
    assert link.session.armed and link.session.mode == "GUIDED"
    assert samples and samples[-1][0] > 0.2 and link.attitude is not None  # it moves north
    link.disarm()
    link.pump(1.5)  # the next HEARTBEAT shows it
    assert not link.session.armed
    assert link.session.counts["ack_timeouts"] == 0
