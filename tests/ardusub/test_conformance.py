"""The project's simulator answers like ArduSub: one MAVLink conversation, two vehicles.

The conversation is a ground station's connect sequence (heartbeat, AUTOPILOT_VERSION, the
named parameters, PARAM_SET, the mission list, HOME_POSITION) and a companion computer's
GUIDED / arm / velocity sequence with the refusals (GUIDED before the EKF has a position, mode
99, a command that does not exist, targets ArduSub ignores), then the guided timeout and the
GCS failsafe. It speaks as two systems, as on a real vehicle: a ground station (255/190) and
an onboard computer (1/191). Each answer is reduced to the fields that must agree (message
types, results, parameter values and types, texts, whether the vehicle moved and where).

* ``test_simulator_answers_like_ardusub`` runs it against the simulator (``sim.emulator`` on
  ``sim.loop``, in this process, on loopback UDP) and compares with :data:`ARDUSUB`, ArduSub
  SITL's answers as recorded;
* ``test_ardusub_sitl_answers_like_the_simulator`` runs it against the real ArduSub SITL
  (``$ARDUSUB_SITL``, one instance for the module) at the same time and compares the two
  field by field (skipped without the binary). Differences on purpose are listed in
  docs/conformance.md and left out here.
"""

from __future__ import annotations

import concurrent.futures
import math
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from bench.support.harness import BOOT_SPEEDUP, ardusub_binary
from protocol.mavlink import ardusub as ml_sub
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link
from protocol.mavlink import vehicle as ml_veh
from protocol.net import free_port
from protocol.scenario import load_scenario
from sim.emulator import ArduSub
from sim.loop import MavlinkVehicle, SimLoop
from sim.service import build_world
from sitl import process

pytestmark = [pytest.mark.ardusub, pytest.mark.sitl, pytest.mark.timeout(200)]
mav2 = ml_link.mav2

#: Parameters a companion computer or ground station reads, compared value and type.
NAMED = ("MAV_SYSID", "MAV_GCS_SYSID", "FRAME_CONFIG", "ARMING_CHECK", "FS_GCS_ENABLE", "FS_GCS_TIMEOUT",
         "FS_PILOT_INPUT", "FS_PILOT_TIMEOUT", "FS_EKF_ACTION", "FS_LEAK_ENABLE", "WPNAV_SPEED",
         "WPNAV_SPEED_UP", "WPNAV_SPEED_DN", "WPNAV_ACCEL", "WPNAV_RADIUS", "PSC_POSXY_P", "PSC_POSZ_P",
         "PSC_VELXY_P", "PSC_VELXY_I", "PSC_VELXY_D", "PSC_VELZ_P", "PSC_JERK_XY", "PSC_JERK_Z",
         "PILOT_SPEED", "ATC_SLEW_YAW", "SURFACE_DEPTH", "BARO_SPEC_GRAV")
ORIGIN = (47.0, 8.0)
NORTH, EAST = (0.5, 0.0, 0.0), (0.0, 0.5, 0.0)
LNED, LOFF = mav2.MAV_FRAME_LOCAL_NED, mav2.MAV_FRAME_LOCAL_OFFSET_NED
BNED, BOFF, BFRD = mav2.MAV_FRAME_BODY_NED, mav2.MAV_FRAME_BODY_OFFSET_NED, mav2.MAV_FRAME_BODY_FRD
#: (name, frame, type mask, velocity, yaw, yaw rate): each must make the vehicle move north.
VELOCITY_TARGETS = (
    ("3527 LOCAL_NED", LNED, 3527, NORTH, 0.0, 0.0),
    ("4039 LOCAL_NED (MAVProxy velocity)", LNED, 4039, NORTH, 0.0, 0.0),
    ("1479 LOCAL_NED (yaw rate 0 given)", LNED, 1479, NORTH, 0.0, 0.0),
    ("2503 LOCAL_NED (yaw 0 given)", LNED, 2503, NORTH, 0.0, 0.0),
    ("3527 LOCAL_OFFSET_NED", LOFF, 3527, NORTH, 0.0, 0.0),
    ("3527 BODY_NED", BNED, 3527, NORTH, 0.0, 0.0),
    ("3527 BODY_OFFSET_NED", BOFF, 3527, NORTH, 0.0, 0.0),
    ("3527 BODY_FRD", BFRD, 3527, NORTH, 0.0, 0.0),
)
MOVING = 0.15  # [m/s] over ground: "it moves"
STILL = 0.1  # [m/s]

#: ArduSub 4.7.0-dev SITL's answers to this conversation (recorded; the live test re-checks them).
ARDUSUB: dict[str, Any] = {
    "heartbeat": {"type": mav2.MAV_TYPE_SUBMARINE, "autopilot": mav2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                  "custom_mode": 19, "base_mode": 81},
    "autopilot_version": {"ack": 0, "answered": True, "flight_sw_version": 0x04070000,
                          "mavlink2": True, "mission_int": True, "param_float": True},
    "autopilot_capabilities": {"ack": 0, "answered": True},
    "params": {"MAV_SYSID": (1.0, 4), "MAV_GCS_SYSID": (255.0, 4), "FRAME_CONFIG": (1.0, 2),
               "ARMING_CHECK": (448.0, 6), "FS_GCS_ENABLE": (2.0, 2), "FS_GCS_TIMEOUT": (5.0, 9),
               "FS_PILOT_INPUT": (2.0, 2), "FS_PILOT_TIMEOUT": (3.0, 9), "FS_EKF_ACTION": (0.0, 2),
               "FS_LEAK_ENABLE": (1.0, 2), "WPNAV_SPEED": (100.0, 9), "WPNAV_SPEED_UP": (250.0, 9),
               "WPNAV_SPEED_DN": (150.0, 9), "WPNAV_ACCEL": (250.0, 9), "WPNAV_RADIUS": (200.0, 9),
               "PSC_POSXY_P": (2.5, 9), "PSC_POSZ_P": (3.0, 9), "PSC_VELXY_P": (5.0, 9),
               "PSC_VELXY_I": (0.5, 9), "PSC_VELXY_D": (0.8, 9), "PSC_VELZ_P": (8.0, 9),
               "PSC_JERK_XY": (5.0, 9), "PSC_JERK_Z": (8.0, 9),
               "PILOT_SPEED": (200.0, 4), "ATC_SLEW_YAW": (6000.0, 9), "SURFACE_DEPTH": (-10.0, 9),
               "BARO_SPEC_GRAV": (1.0, 9)},
    "param_read_index": 65535,
    "param_set": ("WPNAV_SPEED", 150.0, 9, 65535),
    "param_unknown": None,
    "early_guided": {"ack": 4, "text": "Mode change failed: GUIDED requires position"},
    "early_home": {"ack": 0, "answered": False},
    "early_mission_count": 0,
    "mode_99": {"ack": 4, "text": "No such mode 99"},
    "mode_without_custom_flag": {"ack": 2},
    "unknown_command": {"ack": 3},
    "ekf": {"origin_text": True, "origin_sent": True, "home_sent": True},
    "home": {"ack": 0, "answered": True, "at_vehicle": True, "q_nan": True},
    "gps_origin": {"ack": 0, "answered": True, "at_origin": True},
    "mission_count": 1,
    "mission_item_0": {"seq": 0, "frame": 0, "command": 16, "current": 0, "autocontinue": 1, "at_home": True},
    "mission_item_1": ("MISSION_ACK", 13),
    "guided": {"ack": 0, "mode": 4},
    "arm": {"ack": 0, "armed": True, "text": "Arming motors", "home_sent": True},
    "arm_again": {"ack": 0, "text": None},
    "sys_status": {"geofence_healthy": True, "gyro_healthy": True},
    **{f"velocity {name}": "north" for name, *_ in VELOCITY_TARGETS},
    "turn east (2503 yaw 90 deg)": "east-facing",
    "velocity 3527 BODY_FRD after the turn": "east",
    "velocity frame GLOBAL ignored": "still",
    "velocity broadcast target (0, 0)": "north",
    "guided timeout": {"moving_at_2s": True, "still_at_5s": True},
    "gcs_failsafe": {"disarmed": True, "text": "Disarming motors", "cleared": "GCS Failsafe Cleared"},
    "disarm_when_disarmed": {"ack": 0},
}


# --------------------------------------------------------------------------- the conversation
class Link:
    """The other end: one UDP socket that the vehicle sends to, speaking as a ground station
    (255/190) and as an onboard computer (1/191); it keeps both heartbeats going at 1 Hz."""

    def __init__(self, port: int) -> None:
        self.conn = ml_link.connect(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
        self.gcs = ml_link.Codec(255, 190)
        self.companion = ml_link.Codec(1, 191)
        self.gcs_heartbeat = True
        self.next_heartbeat = 0.0
        self.speedup = 1.0  # the vehicle's clock against the wall's: the heartbeats are 1 Hz of its clock
        self.t0 = time.monotonic()
        self.lp: Any = None  # last LOCAL_POSITION_NED
        self.att: Any = None
        self.hb: Any = None
        self.sys_status: Any = None
        self.boot_ms = 0
        self.log: list[Any] = []  # everything the vehicle sent

    def close(self) -> None:
        self.conn.close()

    def send(self, msg: Any, *, as_gcs: bool = False) -> None:
        self.conn.write((self.gcs if as_gcs else self.companion).encode(msg))

    def _heartbeats(self) -> None:
        now = time.monotonic()
        if now < self.next_heartbeat or not self.conn.clients:  # udpin: it has heard the vehicle
            return
        self.next_heartbeat = now + 1.0 / self.speedup
        self.send(ml_comp.companion_heartbeat())
        if self.gcs_heartbeat:
            self.send(mav2.MAVLink_heartbeat_message(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0,
                                                     mav2.MAV_STATE_ACTIVE, 3), as_gcs=True)

    def pump(self, seconds: float, until: Callable[[Any], bool] | None = None,
             every: Callable[[], None] | None = None, period: float = 0.1) -> list[Any]:
        """Read the vehicle's messages for ``seconds`` (or until ``until`` holds for one);
        heartbeats go on, ``every`` is called each ``period`` [s]. Returns what was read."""
        out: list[Any] = []
        end = time.monotonic() + seconds
        next_every = 0.0
        while time.monotonic() < end:
            self._heartbeats()
            if every is not None and time.monotonic() >= next_every:
                next_every = time.monotonic() + period
                every()
            m = self.conn.recv_match(blocking=True, timeout=0.02)
            if m is None or m.get_srcComponent() != 1 or m.get_srcSystem() != 1:
                continue
            kind = m.get_type()
            if kind == "LOCAL_POSITION_NED":
                self.lp = m
            elif kind == "ATTITUDE":
                self.att = m
            elif kind == "HEARTBEAT":
                self.hb = m
            elif kind == "SYS_STATUS":
                self.sys_status = m
            if hasattr(m, "time_boot_ms"):
                self.boot_ms = int(m.time_boot_ms)
            out.append(m)
            self.log.append(m)
            if until is not None and until(m):
                break
        return out

    def command(self, command: int, *params: float, wait: float = 1.5) -> tuple[int | None, list[Any]]:
        """COMMAND_LONG from the companion; (the ack's result or None, everything read until
        then and for 0.3 s after, so that what follows the ack is seen too)."""
        self.send(ml_comp.command_long(1, 1, command, params))
        got = self.pump(wait, until=lambda m: m.get_type() == "COMMAND_ACK" and m.command == command)
        acks = [m for m in got if m.get_type() == "COMMAND_ACK" and m.command == command]
        got += self.pump(0.3)
        return (int(acks[0].result) if acks else None), got

    def speed(self) -> tuple[float, float]:
        return (float(self.lp.vx), float(self.lp.vy)) if self.lp is not None else (0.0, 0.0)


def first(msgs: list[Any], kind: str) -> Any:
    return next((m for m in msgs if m.get_type() == kind), None)


def texts(msgs: list[Any]) -> list[str]:
    return [ml_comp.parse_statustext(m).text for m in msgs if m.get_type() == "STATUSTEXT"]


def is_param(m: Any, name: str) -> bool:
    return bool(m.get_type() == "PARAM_VALUE" and ml_sub.param_id(m.param_id) == name)


def is_text(m: Any, part: str) -> bool:
    return bool(m.get_type() == "STATUSTEXT" and part in ml_comp.parse_statustext(m).text)


def text_like(msgs: list[Any], start: str) -> str | None:
    return next((t for t in texts(msgs) if t.startswith(start)), None)


def direction(vx: float, vy: float) -> str:
    if math.hypot(vx, vy) < STILL:
        return "still"
    if vx > MOVING and abs(vy) < vx:
        return "north"
    if vy > MOVING and abs(vx) < vy:
        return "east"
    return f"other ({vx:+.2f}, {vy:+.2f})"


def near(lat_e7: int, lon_e7: int, latlon: tuple[float, float], tol_m: float = 1.0) -> bool:
    dn = (lat_e7 * 1e-7 - latlon[0]) * 111_320.0
    de = (lon_e7 * 1e-7 - latlon[1]) * 111_320.0 * math.cos(math.radians(latlon[0]))
    return math.hypot(dn, de) < tol_m


def converse(link: Link, *, position_timeout: float,
             speedup: Callable[[Link, float], None] | None = None) -> dict[str, Any]:
    """The conversation; every answer reduced to comparable fields. ``speedup``: how to run the
    vehicle's clock faster while it waits for a position (ArduSub SITL: :func:`set_speedup`; the
    simulator's EKF is ready after 4 s)."""
    a: dict[str, Any] = {}
    got = link.pump(30.0, until=lambda m: m.get_type() == "HEARTBEAT")
    hb = first(got, "HEARTBEAT")
    assert hb is not None, "no HEARTBEAT from the vehicle"
    a["heartbeat"] = {"type": hb.type, "autopilot": hb.autopilot, "custom_mode": hb.custom_mode,
                      "base_mode": hb.base_mode}
    link.pump(0.2)

    # ---- a ground station connects (before the EKF has a position)
    res, got = link.command(mav2.MAV_CMD_REQUEST_MESSAGE, mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    av = first(got, "AUTOPILOT_VERSION")
    cap = int(av.capabilities) if av is not None else 0
    a["autopilot_version"] = {"ack": res, "answered": av is not None,
                              "flight_sw_version": av.flight_sw_version if av is not None else None,
                              "mavlink2": bool(cap & mav2.MAV_PROTOCOL_CAPABILITY_MAVLINK2),
                              "mission_int": bool(cap & mav2.MAV_PROTOCOL_CAPABILITY_MISSION_INT),
                              "param_float": bool(cap & mav2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)}
    a["_capabilities"] = cap
    res, got = link.command(mav2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    a["autopilot_capabilities"] = {"ack": res, "answered": first(got, "AUTOPILOT_VERSION") is not None}

    res, got = link.command(mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
    a["early_guided"] = {"ack": res, "text": text_like(got, "Mode change failed")}
    res, got = link.command(mav2.MAV_CMD_REQUEST_MESSAGE, mav2.MAVLINK_MSG_ID_HOME_POSITION)
    a["early_home"] = {"ack": res, "answered": first(got, "HOME_POSITION") is not None}
    link.send(mav2.MAVLink_mission_request_list_message(1, 1, 0), as_gcs=True)
    got = link.pump(1.5, until=lambda m: m.get_type() == "MISSION_COUNT")
    mc = first(got, "MISSION_COUNT")
    a["early_mission_count"] = mc.count if mc is not None else None

    params: dict[str, tuple[float, int]] = {}
    index: set[int] = set()
    deadline = time.monotonic() + 6.0
    while time.monotonic() < deadline and len(params) < len(NAMED):
        for name in [n for n in NAMED if n not in params][:8]:  # ArduPilot queues only a few reads
            link.send(mav2.MAVLink_param_request_read_message(1, 1, name.encode(), -1), as_gcs=True)
        for m in link.pump(0.4):
            if m.get_type() == "PARAM_VALUE" and ml_sub.param_id(m.param_id) in NAMED:
                params[ml_sub.param_id(m.param_id)] = (round(float(m.param_value), 5), int(m.param_type))
                index.add(int(m.param_index))
    a["params"] = params
    a["param_read_index"] = index.pop() if len(index) == 1 else sorted(index)
    link.send(mav2.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", 150.0, ml_sub.PARAM_REAL32), as_gcs=True)
    got = link.pump(1.5, until=lambda m: is_param(m, "WPNAV_SPEED"))
    pv = first([m for m in got if is_param(m, "WPNAV_SPEED")], "PARAM_VALUE")
    a["param_set"] = (None if pv is None else ("WPNAV_SPEED", round(float(pv.param_value), 5),
                                               int(pv.param_type), int(pv.param_index)))
    link.send(mav2.MAVLink_param_set_message(1, 1, b"WPNAV_SPEED", 100.0, ml_sub.PARAM_REAL32), as_gcs=True)
    link.send(mav2.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1), as_gcs=True)
    got = link.pump(1.0, until=lambda m: is_param(m, "NO_SUCH_PARAM"))
    unknown = [m for m in got if is_param(m, "NO_SUCH_PARAM")]
    a["param_unknown"] = None if not unknown else "answered"

    # ---- refusals
    res, got = link.command(mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 99)
    a["mode_99"] = {"ack": res, "text": text_like(got, "No such mode")}
    res, _ = link.command(mav2.MAV_CMD_DO_SET_MODE, 0, 4)
    a["mode_without_custom_flag"] = {"ack": res}
    res, _ = link.command(31000, 1, 2, 3)
    a["unknown_command"] = {"ack": res}

    # ---- wait for a position: GUIDED once a second until accepted
    if speedup is not None:
        speedup(link, BOOT_SPEEDUP)
    guided = None
    deadline = time.monotonic() + position_timeout
    while time.monotonic() < deadline:
        res, got = link.command(mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
        if res == mav2.MAV_RESULT_ACCEPTED:
            guided = res
            break
        link.pump(0.7)
    seen = list(link.log)  # from boot until GUIDED was accepted
    assert guided is not None, f"GUIDED still refused after {position_timeout:g} s: {texts(seen)[-5:]}"
    if speedup is not None:
        speedup(link, 1.0)
    got = link.pump(1.0, until=lambda m: m.get_type() == "HEARTBEAT")
    a["guided"] = {"ack": guided, "mode": link.hb.custom_mode}
    a["ekf"] = {"origin_text": any("origin set" in t for t in texts(seen)),
                "origin_sent": first(seen, "GPS_GLOBAL_ORIGIN") is not None,
                "home_sent": first(seen, "HOME_POSITION") is not None}
    a["_ekf_texts"] = [t for t in texts(seen) if t.startswith("EKF")]

    # ---- the ground station's home and mission, now that there is a position
    here = link.lp
    res, got = link.command(mav2.MAV_CMD_REQUEST_MESSAGE, mav2.MAVLINK_MSG_ID_HOME_POSITION)
    home = first(got, "HOME_POSITION")
    at = ml_veh.ned_to_latlon(ORIGIN, float(here.x), float(here.y)) if here is not None else ORIGIN
    a["home"] = {"ack": res, "answered": home is not None,
                 "at_vehicle": home is not None and near(home.latitude, home.longitude, at, 2.0),
                 "q_nan": home is not None and all(math.isnan(q) for q in home.q)}
    res, got = link.command(mav2.MAV_CMD_REQUEST_MESSAGE, mav2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN)
    go = first(got, "GPS_GLOBAL_ORIGIN")
    a["gps_origin"] = {"ack": res, "answered": go is not None,
                       "at_origin": go is not None and near(go.latitude, go.longitude, ORIGIN)}
    link.send(mav2.MAVLink_mission_request_list_message(1, 1, 0), as_gcs=True)
    got = link.pump(1.5, until=lambda m: m.get_type() == "MISSION_COUNT")
    mc = first(got, "MISSION_COUNT")
    a["mission_count"] = mc.count if mc is not None else None
    link.send(mav2.MAVLink_mission_request_int_message(1, 1, 0, 0), as_gcs=True)
    got = link.pump(1.5, until=lambda m: m.get_type() == "MISSION_ITEM_INT")
    it = first(got, "MISSION_ITEM_INT")
    a["mission_item_0"] = None if it is None else {
        "seq": it.seq, "frame": it.frame, "command": it.command, "current": it.current,
        "autocontinue": it.autocontinue,
        "at_home": home is not None and near(it.x, it.y, (home.latitude * 1e-7, home.longitude * 1e-7))}
    link.send(mav2.MAVLink_mission_request_int_message(1, 1, 1, 0), as_gcs=True)
    got = link.pump(1.5, until=lambda m: m.get_type() in ("MISSION_ACK", "MISSION_ITEM_INT"))
    ma = next((m for m in got if m.get_type() in ("MISSION_ACK", "MISSION_ITEM_INT")), None)
    a["mission_item_1"] = None if ma is None else (ma.get_type(), getattr(ma, "type", None))
    link.send(mav2.MAVLink_mission_ack_message(1, 1, 0, 0), as_gcs=True)
    a["_fence_rally"] = {}
    for mtype in (mav2.MAV_MISSION_TYPE_FENCE, mav2.MAV_MISSION_TYPE_RALLY):
        link.send(mav2.MAVLink_mission_request_list_message(1, 1, mtype), as_gcs=True)
        got = link.pump(1.0, until=lambda m: m.get_type() in ("MISSION_COUNT", "MISSION_ACK"))
        r = next((m for m in got if m.get_type() in ("MISSION_COUNT", "MISSION_ACK")), None)
        a["_fence_rally"][mtype] = (None if r is None
                                    else (r.get_type(), getattr(r, "count", getattr(r, "type", None))))

    # ---- the companion arms and flies velocity targets
    res, got = link.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    got += link.pump(1.0, until=lambda m: m.get_type() == "HEARTBEAT")
    a["arm"] = {"ack": res, "armed": bool(link.hb.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED),
                "text": text_like(got, "Arming"), "home_sent": first(got, "HOME_POSITION") is not None}
    res, got = link.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    a["arm_again"] = {"ack": res, "text": text_like(got, "Arming")}
    link.pump(1.2, until=lambda m: m.get_type() == "SYS_STATUS")
    ss = link.sys_status
    a["sys_status"] = None if ss is None else {
        "geofence_healthy": bool(ss.onboard_control_sensors_health & mav2.MAV_SYS_STATUS_GEOFENCE),
        "gyro_healthy": bool(ss.onboard_control_sensors_health & mav2.MAV_SYS_STATUS_SENSOR_3D_GYRO)}
    a["_sys_status_present"] = None if ss is None else int(ss.onboard_control_sensors_present)

    def fly(frame: int, mask: int, v: tuple[float, float, float], yaw: float, rate: float, seconds: float,
            target: tuple[int, int] = (1, 1)) -> str:
        msg = mav2.MAVLink_set_position_target_local_ned_message(0, target[0], target[1], frame, mask,
                                                                 0, 0, 0, *v, 0, 0, 0, yaw, rate)
        link.pump(seconds, every=lambda: link.send(msg))
        return direction(*link.speed())

    def stop() -> None:
        fly(LNED, 3527, (0.0, 0.0, 0.0), 0.0, 0.0, 1.2)

    for name, frame, mask, v, yaw, rate in VELOCITY_TARGETS:
        a[f"velocity {name}"] = fly(frame, mask, v, yaw, rate, 1.6)
    stop()
    fly(LNED, 2503, (0.0, 0.0, 0.0), math.pi / 2, 0.0, 3.0)
    a["turn east (2503 yaw 90 deg)"] = ("east-facing" if link.att is not None
                                        and abs(float(link.att.yaw) - math.pi / 2) < 0.2
                                        else f"yaw {getattr(link.att, 'yaw', None)}")
    a["velocity 3527 BODY_FRD after the turn"] = fly(BFRD, 3527, NORTH, 0.0, 0.0, 1.6)
    stop()
    a["velocity frame GLOBAL ignored"] = fly(mav2.MAV_FRAME_GLOBAL, 3527, NORTH, 0.0, 0.0, 1.5)
    stop()
    a["velocity broadcast target (0, 0)"] = fly(LNED, 3527, NORTH, 0.0, 0.0, 1.5, target=(0, 0))

    # ---- the guided timeout: the last target is north 0.5 m/s
    fly(LNED, 3527, NORTH, 0.0, 0.0, 1.5)
    link.pump(2.0)
    moving = direction(*link.speed()) == "north"
    link.pump(3.0)
    a["guided timeout"] = {"moving_at_2s": moving, "still_at_5s": direction(*link.speed()) == "still"}

    # ---- the GCS failsafe: the ground station's heartbeat stops, the companion's goes on
    # (FS_GCS_TIMEOUT 2 s instead of 5 to keep this short: PARAM_SET takes effect at once)
    link.send(mav2.MAVLink_param_set_message(1, 1, b"FS_GCS_TIMEOUT", 2.0, ml_sub.PARAM_REAL32), as_gcs=True)
    link.pump(0.5, until=lambda m: is_param(m, "FS_GCS_TIMEOUT"))
    link.gcs_heartbeat = False
    boot_s = link.boot_ms / 1000.0
    got = link.pump(8.0, until=lambda m: is_text(m, "Disarming"))
    got += link.pump(1.2, until=lambda m: m.get_type() == "HEARTBEAT")
    disarmed = not (link.hb.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED)
    link.gcs_heartbeat = True
    link.next_heartbeat = 0.0
    back = link.pump(3.0, until=lambda m: is_text(m, "Cleared"))
    a["gcs_failsafe"] = {"disarmed": disarmed, "text": text_like(got, "Disarming"),
                         "cleared": text_like(back, "GCS Failsafe")}
    a["_gcs_failsafe_warning"] = (boot_s, text_like(got, "MYGCS"))
    res, _ = link.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    a["disarm_when_disarmed"] = {"ack": res}
    return a


SCENARIO = """
[map]
size = [60, 60]
obstacles = []
cell_size = 1.0

[vehicle]
start = [0.0, 0.0]
speed = 1.0
max_speed = 2.0
time_constant = 0.5

[current]
model = "uniform"
speed = 0.0
direction_deg = 0.0

[sim]
depth = 0.0
origin = [47.0, 8.0]
ekf_delay_s = 4.0
"""


def run_simulator(tmp: Path) -> dict[str, Any]:
    """The conversation with the simulator (as ``python -m sim`` builds it, without the bus)."""
    path = tmp / "conformance.toml"
    path.write_text(SCENARIO)
    world, opts = build_world(load_scenario(path))
    port = free_port(socket.SOCK_DGRAM)
    link = Link(port)
    conn = ml_link.connect(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    vehicle = MavlinkVehicle(conn, ArduSub(world, origin=opts["origin"], ekf_delay=opts["ekf_delay"]))
    loop = SimLoop(vehicle, rate_hz=50.0)
    stop = threading.Event()
    th = threading.Thread(target=loop.run, args=(stop,), name="sim", daemon=True)
    th.start()
    try:
        return converse(link, position_timeout=15.0)
    finally:
        stop.set()
        th.join(timeout=5.0)
        conn.close()
        link.close()


def set_speedup(link: Link, speedup: float) -> None:
    """ArduSub SITL's clock ``speedup`` times the wall's (PARAM_SET SIM_SPEEDUP until echoed: its own
    physics applies it at the next step, libraries/SITL/SIM_Aircraft.cpp); the heartbeats keep pace."""
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        link.send(mav2.MAVLink_param_set_message(1, 1, b"SIM_SPEEDUP", speedup, ml_sub.PARAM_REAL32),
                  as_gcs=True)
        got = link.pump(1.0, until=lambda m: is_param(m, "SIM_SPEEDUP"))
        if any(is_param(m, "SIM_SPEEDUP") and abs(float(m.param_value) - speedup) < 1e-4 for m in got):
            link.speedup = speedup
            return
    raise AssertionError(f"ArduSub SITL did not take SIM_SPEEDUP {speedup:g}")


def run_ardusub(tmp: Path) -> dict[str, Any]:
    port = free_port(socket.SOCK_DGRAM)
    link = Link(port)
    try:
        with process.start(serial0_udp_port=port, parent=tmp):
            return converse(link, position_timeout=75.0, speedup=set_speedup)
    finally:
        link.close()


@pytest.fixture(scope="module")
def answers(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """Both conversations at once (ArduSub's EKF needs ~40 s, so they overlap)."""
    tmp = tmp_path_factory.mktemp("conformance")
    t0 = time.monotonic()
    out: dict[str, Any] = {}
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        sim = pool.submit(run_simulator, tmp)
        real = pool.submit(run_ardusub, tmp) if ardusub_binary() is not None else None
        out.update(sim=sim.result(), ardusub=real.result() if real is not None else None)
    out["seconds"] = time.monotonic() - t0
    yield out


def public(a: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in a.items() if not k.startswith("_")}


def diff(x: dict[str, Any], y: dict[str, Any]) -> list[str]:
    return [f"{k}: {x.get(k)!r} != {y.get(k)!r}" for k in sorted(set(x) | set(y)) if x.get(k) != y.get(k)]


def test_simulator_answers_like_ardusub(answers: dict[str, Any]) -> None:
    sim = answers["sim"]
    assert diff(public(sim), ARDUSUB) == []
    assert sim["_fence_rally"] == {1: ("MISSION_COUNT", 0), 2: ("MISSION_COUNT", 0)}
    print(f"conformance conversation(s): {answers['seconds']:.1f} s")


def test_ardusub_sitl_answers_like_the_simulator(answers: dict[str, Any]) -> None:
    if answers["ardusub"] is None:
        pytest.skip("$ARDUSUB_SITL is not set (an ArduSub SITL binary; ./waf configure --board sitl && "
                    "./waf sub)")
    real, sim = answers["ardusub"], answers["sim"]
    print(f"ArduSub conformance conversation: {answers['seconds']:.1f} s; EKF texts {real['_ekf_texts']}")
    assert diff(public(real), public(sim)) == []
    assert diff(public(real), ARDUSUB) == []  # the recorded table is still what ArduSub says
    # what the simulator claims is a subset of ArduSub's
    assert sim["_capabilities"] & ~real["_capabilities"] == 0
    assert sim["_sys_status_present"] & ~real["_sys_status_present"] == 0
    assert real["_fence_rally"] == sim["_fence_rally"]
    boot_s, warning = real["_gcs_failsafe_warning"]
    if boot_s > 35.0 and sim["_gcs_failsafe_warning"][0] > 35.0:
        assert warning == sim["_gcs_failsafe_warning"][1] == "MYGCS: 255, heartbeat lost"

