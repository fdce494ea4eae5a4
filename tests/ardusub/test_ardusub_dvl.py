"""ArduPilot's own ArduSub SITL (``$ARDUSUB_SITL``) with GPS disabled navigates on the DVL client's
feed: without it GUIDED is refused ("requires position"); once the DVL client feeds EKF3 through a
spare serial port (VISION_POSITION_DELTA, DISTANCE_SENSOR; services.dvl.feed), GUIDED is accepted
within 30 s of the DVL's first report (issue 17's target; measured here: under 5 s, the DVL reporting
from the SITL's boot, as on a vehicle).

The DVL is the test's own TCP server speaking Water Linked's protocol for a vehicle at rest (the
SITL's vehicle floats still at the surface); the ground station is the test (system 255) on SERIAL0,
setting the EKF origin a GPS-less vehicle needs (SET_GPS_GLOBAL_ORIGIN). ArduSub's parameters are
those docs/dvl.md lists ("Feeding the autopilot").
"""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from bench.support.harness import BOOT_SPEEDUP, ardusub_binary
from deploy import procs
from protocol import dvl as wl
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link
from protocol.net import free_port
from sitl import process as sitl_process
from sitl.setup import serial_port

BINARY = ardusub_binary()
pytestmark = [
    pytest.mark.sitl, pytest.mark.ardusub,
    pytest.mark.skipif(BINARY is None, reason="$ARDUSUB_SITL is not set (an ArduSub SITL binary; "
                                              "./waf configure --board sitl && ./waf sub)"),
]
ROOT = Path(__file__).resolve().parents[2]
#: GPS off, EKF3 position and velocity from external navigation (the DVL), rangefinder over MAVLink
NO_GPS_DVL = {"GPS1_TYPE": 0, "AHRS_EKF_TYPE": 3, "EK3_ENABLE": 1, "EK2_ENABLE": 0, "VISO_TYPE": 1,
              "EK3_SRC1_POSXY": 6, "EK3_SRC1_VELXY": 6, "EK3_SRC1_POSZ": 1, "RNGFND1_TYPE": 10}
GUIDED_CMD = ml_link.mav2.MAV_CMD_DO_SET_MODE
REFUSED_S = 45.0  # [s] of the SITL's clock without the DVL feed, GUIDED refused throughout


def still_report() -> bytes:
    tov = int(time.time() * 1e6)
    beams = tuple(wl.Transducer(id=i, velocity=0.0, distance=5.41, rssi=-35.0, nsd=-95.0, beam_valid=True)
                  for i in range(4))
    return wl.encode(wl.VelocityReport(time=200.0, vx=0.0, vy=0.0, vz=0.0, fom=0.002,
                                       covariance=((4e-6, 0, 0), (0, 4e-6, 0), (0, 0, 4e-6)), altitude=5.0,
                                       transducers=beams, velocity_valid=True, time_of_validity=tov,
                                       time_of_transmission=tov + 20_000))


class GroundStation:
    """The test's ground station on SERIAL0 (system 255): heartbeat, the EKF origin every 5 s, GUIDED
    asked for every 2 s; what ArduSub answers is kept."""

    def __init__(self, sp: sitl_process.SitlProcess) -> None:
        self.conn = ml_link.connect(f"udpin:127.0.0.1:{sp.serial0_udp_port}", source_system=255,
                               source_component=190)
        self.acks: list[tuple[float, int]] = []
        self.texts: list[str] = []
        self.gps_fixes: list[int] = []
        self.boot_ms = 0.0  # the SITL's clock: the latest time_boot_ms it sent [ms]

    def fly(self, until: float, *, speedup: float = 1.0, boot_s: float = math.inf) -> bool:
        """Until ``until`` (monotonic), the SITL's own clock at ``boot_s`` [s] (its ``time_boot_ms``)
        or GUIDED accepted (True). ``speedup``: the SITL's, the periods above are of its clock."""
        hb = origin = ask = -math.inf
        while (now := time.monotonic()) < until and self.boot_ms < 1000.0 * boot_s:
            if now - hb >= 1.0 / speedup:
                self.conn.mav.send(ml_comp.ground_station_heartbeat())
                hb = now
            if now - origin >= 5.0 / speedup:
                self.conn.mav.send(ml_comp.set_gps_global_origin(1, 47.0, 8.0, 0.0))
                origin = now
            if now - ask >= 2.0 / speedup:
                self.conn.mav.send(ml_comp.set_mode_command(1, 1, "GUIDED"))
                ask = now
            m = self.conn.recv_match(blocking=True, timeout=0.2 / speedup)
            if m is None:
                continue
            kind = m.get_type()
            if getattr(m, "time_boot_ms", None) is not None and m.get_srcSystem() == 1:
                self.boot_ms = max(self.boot_ms, float(m.time_boot_ms))
            if kind == "STATUSTEXT":
                self.texts.append(m.text)
            elif kind == "GPS_RAW_INT":
                self.gps_fixes.append(m.fix_type)
            elif kind == "COMMAND_ACK" and m.command == GUIDED_CMD:
                self.acks.append((now, m.result))
                if m.result == ml_link.mav2.MAV_RESULT_ACCEPTED:
                    return True
        return False


def test_without_the_dvl_feed_guided_is_refused(tmp_path: Path) -> None:
    """Refused through REFUSED_S of the SITL's clock (longer than a GPS vehicle's 30-40 s to GUIDED),
    run at BOOT_SPEEDUP (nothing here runs on wall time but the ground station, paced to the SITL)."""
    sp = sitl_process.start(BINARY, params=NO_GPS_DVL, parent=tmp_path, speedup=BOOT_SPEEDUP)
    gcs = GroundStation(sp)
    try:
        assert not gcs.fly(time.monotonic() + 60.0, speedup=BOOT_SPEEDUP, boot_s=REFUSED_S)
        assert gcs.boot_ms >= 1000.0 * REFUSED_S, gcs.boot_ms  # the whole window, not the wall deadline
        assert gcs.acks and all(r != ml_link.mav2.MAV_RESULT_ACCEPTED for _, r in gcs.acks)
        assert any("requires position" in t for t in gcs.texts), gcs.texts[-10:]
        assert all(f < 2 for f in gcs.gps_fixes)  # GPS off: never a fix
    finally:
        gcs.conn.close()
        sp.close()


def test_guided_on_dvl_navigation_without_gps(tmp_path: Path) -> None:
    """The DVL runs from boot, as on a vehicle: GUIDED within 30 s of its first report."""
    server = socket.create_server(("127.0.0.1", 0))
    server.settimeout(60.0)
    stop = threading.Event()
    first_report: list[float] = []
    log = open(tmp_path / "dvl.log", "wb")

    def serve() -> None:
        try:
            conn, _ = server.accept()
        except OSError:
            return
        with conn:
            while not stop.wait(0.2):  # 5 Hz, an A50 at 5 m altitude
                try:
                    conn.sendall(still_report())
                except OSError:
                    return
                if not first_report:
                    first_report.append(time.monotonic())

    feeder = threading.Thread(target=serve, daemon=True)
    feeder.start()
    sp = sitl_process.start(BINARY, params=NO_GPS_DVL, parent=tmp_path)
    gcs = GroundStation(sp)
    dvl_cmd = [sys.executable, "-m", "services.dvl", "--host", "127.0.0.1", "--port",
               str(server.getsockname()[1]), "--mavlink", f"tcp:127.0.0.1:{serial_port(sp.instance, 1)}",
               "--mode", "peer", "--listen", f"tcp/127.0.0.1:{free_port()}", "--vehicle", "dvlsitl"]
    dvl = subprocess.Popen(dvl_cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    try:
        assert gcs.fly(time.monotonic() + 60.0), gcs.texts[-10:]
        assert first_report
        took = gcs.acks[-1][0] - first_report[0]
        assert took < 30.0, took
        assert any("fusing odometry" in t for t in gcs.texts), gcs.texts
        assert all(f < 2 for f in gcs.gps_fixes)
    finally:
        stop.set()
        procs.stop(dvl, 10.0)
        server.close()
        feeder.join(timeout=5.0)
        gcs.conn.close()
        sp.close()
        log.close()
