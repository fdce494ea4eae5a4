"""The DVL client feeding the autopilot over real MAVLink (UDP on loopback), as BlueOS's DVL
extension does: the test is the DVL (its own TCP server sending Water Linked reports) and the
autopilot (a pymavlink endpoint, system 1 component 1), the client a process.

What must hold: each valid bottom-track report becomes one VISION_POSITION_DELTA (velocity x time
delta, confidence from the fom) and one DISTANCE_SENSOR (the altitude) from system 1 component
197; the client asks the autopilot for ATTITUDE; another component's VISION_POSITION_DELTA stops
the feed for good with one error event.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bench.support.harness import query_status, wait_for
from deploy import procs
from protocol import keys
from protocol.bus import subscribe_decoded
from protocol.mavlink import ardusub as ml_sub
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link
from protocol.mavlink import vehicle as ml_veh
from protocol.messages import Event
from protocol.net import free_port
from tests.support.peer import listening_peer
from tests.unit.protocol.test_dvl import VELOCITY

pytestmark = pytest.mark.process

ROOT = Path(__file__).resolve().parents[4]
VEHICLE = "dvlfeed"
REPORT = (VELOCITY.replace('"vx": -3.713480691658333e-05', '"vx": 0.5')
          .replace('"time": 106.3935775756836', '"time": 200.0').encode() + b"\n")


def test_the_client_feeds_the_ekf_and_refuses_a_second_feeder(tmp_path: Path) -> None:
    dvl_server = socket.create_server(("127.0.0.1", 0))
    dvl_server.settimeout(30.0)
    mav_port = free_port()
    autopilot = ml_link.connect(f"udpin:127.0.0.1:{mav_port}", source_system=1, source_component=1)
    log = open(tmp_path / "dvl.log", "wb")
    with listening_peer() as (session, endpoint):
        lock = threading.Lock()
        events: list[Event] = []
        sub = subscribe_decoded(session, keys.event(VEHICLE), Event, events.append, lock=lock)
        proc = subprocess.Popen(
            [sys.executable, "-m", "services.dvl", "--host", "127.0.0.1", "--port",
             str(dvl_server.getsockname()[1]), "--mavlink", f"udpout:127.0.0.1:{mav_port}", "--mode", "peer",
             "--connect", endpoint, "--vehicle", VEHICLE], cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        try:
            conn, _ = dvl_server.accept()
            with conn:
                conn.recv(4096)  # get_config

                def received(kinds: set[str], n: int, timeout: float) -> dict[str, list]:  # type: ignore[type-arg]
                    got: dict[str, list] = {k: [] for k in kinds}  # type: ignore[type-arg]
                    deadline = time.monotonic() + timeout
                    while time.monotonic() < deadline and min(len(v) for v in got.values()) < n:
                        m = autopilot.recv_match(blocking=True, timeout=0.2)
                        if m is not None and m.get_type() in kinds:
                            got[m.get_type()].append(m)
                    return got

                # the client heartbeats; once the autopilot's HEARTBEAT is heard, it asks for ATTITUDE
                wait_for(lambda: autopilot.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5), 20.0,
                         "the client's heartbeat")
                autopilot.mav.send(ml_veh.vehicle_heartbeat("GUIDED", True))
                got = received({"COMMAND_LONG"}, 1, 10.0)
                cmd = got["COMMAND_LONG"][0]
                assert cmd.command == ml_link.mav2.MAV_CMD_SET_MESSAGE_INTERVAL
                assert (cmd.param1, cmd.param2) == (ml_sub.TELEMETRY["ATTITUDE"], 100_000.0)

                for _ in range(3):
                    conn.sendall(REPORT)
                got = received({"VISION_POSITION_DELTA", "DISTANCE_SENSOR"}, 3, 15.0)
                deltas, ranges = got["VISION_POSITION_DELTA"], got["DISTANCE_SENSOR"]
                assert len(deltas) == 3 and len(ranges) == 3
                for d in deltas:
                    assert (d.get_srcSystem(), d.get_srcComponent()) == (1, ml_comp.DVL_COMPONENT)
                    assert d.time_delta_usec == 200_000 and d.time_usec == 1638191471563017
                    assert d.position_delta[0] == pytest.approx(0.1, abs=1e-6)
                    assert d.confidence == pytest.approx(99.96, abs=0.01)
                assert all(r.current_distance == 49 and r.orientation == 25 for r in ranges)

                # another component feeds the EKF: one error event, and the feed stops for good
                other = ml_link.sender(autopilot, source_system=1, source_component=240)
                other.send(ml_comp.vision_position_delta(1, 100_000, (0, 0, 0), (0.05, 0, 0), 90.0))
                ev = wait_for(lambda: [e for e in events if e.kind == "dvl"
                                       and e.data.get("state") == "other_feeder"], 10.0,
                              "the other_feeder event")
                assert ev[0].level == "error" and ev[0].data["component"] == 240
                for _ in range(3):
                    conn.sendall(REPORT)

                def status() -> dict | None:  # type: ignore[type-arg]
                    st = query_status(session, VEHICLE, "dvl", timeout=2.0)
                    return None if st is None else st.details

                st = wait_for(lambda: (s := status()) is not None and s["published"] == 6 and s, 15.0,
                              "all six reports published")
                feed = st["autopilot_feed"]
                assert feed["fed"] == 3 and feed["skipped"] == 3 and "component 240" in feed["refused"]
                late = received({"VISION_POSITION_DELTA"}, 1, 1.0)["VISION_POSITION_DELTA"]
                assert not [m for m in late if m.get_srcComponent() == ml_comp.DVL_COMPONENT]
                # the event and the status reply reach this session by different ways: wait for the event
                wait_for(lambda: any(e.data.get("state") == "other_feeder" for e in list(events)), 10.0,
                         "the other_feeder event")
                with lock:
                    assert len([e for e in events if e.data.get("state") == "other_feeder"]) == 1
        finally:
            sub.undeclare()
            procs.stop(proc, 10.0)
            dvl_server.close()
            autopilot.close()
            log.close()
