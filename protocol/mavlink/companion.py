"""The companion computer's side of MAVLink (docs/ICD.md, "MAVLink"): the messages the controller and
the tools send a vehicle (heartbeat, velocity setpoints, commands, EKF origin, parameters) and the
parsers of what the vehicle sends them. Pure builders and parsers (no IO).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from protocol.frames import ned_to_heading_frame
from protocol.mavlink.ardusub import (
    ARM_FORCE_MAGIC,
    DVL_WATER_TRACK_NAME,
    POSITION_VELOCITY_MASK,
    VELOCITY_ONLY_MASK,
    YAW_IGNORE,
    mode_name,
    mode_number,
    param_id,
)
from protocol.mavlink.link import MavlinkError, Message, finite3, mav2

# --------------------------------------------------------------------------- heartbeat


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """The fields of a HEARTBEAT that matter here."""

    mav_type: int
    autopilot: int
    mode: str
    custom_mode: int
    armed: bool
    system_status: int

    @property
    def is_submarine(self) -> bool:
        return self.mav_type == mav2.MAV_TYPE_SUBMARINE


def parse_heartbeat(msg: Message) -> Heartbeat:
    return Heartbeat(
        mav_type=int(msg.type), autopilot=int(msg.autopilot), mode=mode_name(msg.custom_mode),
        custom_mode=int(msg.custom_mode),
        armed=bool(msg.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED),
        system_status=int(msg.system_status))


def companion_heartbeat() -> Message:
    """The HEARTBEAT of a companion computer: ``MAV_TYPE_ONBOARD_CONTROLLER`` (not a GCS)."""
    return mav2.MAVLink_heartbeat_message(mav2.MAV_TYPE_ONBOARD_CONTROLLER, mav2.MAV_AUTOPILOT_INVALID,
                                          0, 0, mav2.MAV_STATE_ACTIVE, 3)


#: A ground station's component (Mission Planner, QGroundControl, MAVProxy use it), with system
#: GCS_SYSTEM: ArduSub's MAV_GCS_SYSID, whose HEARTBEAT holds off its GCS failsafe.
GROUND_STATION_COMPONENT = mav2.MAV_COMP_ID_MISSIONPLANNER  # 190


def ground_station_heartbeat() -> Message:
    """The HEARTBEAT of a ground station (a pilot): ``MAV_TYPE_GCS``."""
    return mav2.MAVLink_heartbeat_message(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0,
                                          mav2.MAV_STATE_ACTIVE, 3)


# --------------------------------------------------------------------------- setpoints
#: Velocity frames the controller can send in (``--frame``): ``local_ned`` (MAV_FRAME_LOCAL_NED,
#: north/east/down) or ``body_frd`` (MAV_FRAME_BODY_FRD, forward/right/down along the heading,
#: ArduSub 4.5+; ArduPilot PR #24426).
SETPOINT_FRAMES = {"local_ned": mav2.MAV_FRAME_LOCAL_NED, "body_frd": mav2.MAV_FRAME_BODY_FRD}


def velocity_setpoint(target_system: int, target_component: int, v_ned: Sequence[float], *,
                      time_boot_ms: int = 0, yaw: float | None = None, frame: str = "local_ned",
                      vehicle_yaw: float | None = None) -> Message:
    """SET_POSITION_TARGET_LOCAL_NED commanding velocity ``v_ned`` [m/s] (north, east, down).

    ``yaw`` [rad]: a heading target as well (type mask 2503 instead of 3527; None: the vehicle
    keeps its own heading). ``frame`` ``body_frd`` sends the velocity along the vehicle's heading
    ``vehicle_yaw`` [rad] (required then; :func:`protocol.frames.ned_to_heading_frame`)."""
    if frame not in SETPOINT_FRAMES:
        raise MavlinkError(f"frame must be one of {', '.join(SETPOINT_FRAMES)}, got {frame!r}")
    v = finite3("velocity", v_ned)
    if frame == "body_frd":
        if vehicle_yaw is None or not math.isfinite(vehicle_yaw):
            raise MavlinkError("a body_frd setpoint needs the vehicle's heading (ATTITUDE yaw)")
        v = ned_to_heading_frame(v, vehicle_yaw)
    return _position_target(target_system, target_component, SETPOINT_FRAMES[frame], VELOCITY_ONLY_MASK,
                            (0.0, 0.0, 0.0), v, time_boot_ms, yaw)


def _position_target(target_system: int, target_component: int, frame: int, mask: int,
                     p: Sequence[float], v: Sequence[float], time_boot_ms: int, yaw: float | None) -> Message:
    """SET_POSITION_TARGET_LOCAL_NED of ``p`` [m], ``v`` [m/s] with type ``mask``; a heading target
    ``yaw`` [rad] clears its yaw-ignore bit (None: the vehicle keeps its own heading)."""
    if yaw is not None:
        if not math.isfinite(yaw):
            raise MavlinkError(f"yaw must be finite [rad], got {yaw!r}")
        mask &= ~YAW_IGNORE
    return mav2.MAVLink_set_position_target_local_ned_message(
        int(time_boot_ms) & 0xFFFFFFFF, target_system, target_component, frame,
        mask, p[0], p[1], p[2], v[0], v[1], v[2], 0.0, 0.0, 0.0, 0.0 if yaw is None else float(yaw), 0.0)


# --------------------------------------------------------------------------- commands


def position_velocity_setpoint(target_system: int, target_component: int, p_ned: Sequence[float],
                               v_ned: Sequence[float], *, time_boot_ms: int = 0,
                               yaw: float | None = None) -> Message:
    """SET_POSITION_TARGET_LOCAL_NED in MAV_FRAME_LOCAL_NED commanding position ``p_ned`` [m] (north,
    east, down from the EKF origin: the frame of LOCAL_POSITION_NED) with velocity ``v_ned`` [m/s]
    as feed-forward (type mask :data:`POSITION_VELOCITY_MASK`, 3520; 2496 with a heading target
    ``yaw`` [rad])."""
    p = finite3("position", p_ned)
    v = finite3("velocity", v_ned)
    return _position_target(target_system, target_component, mav2.MAV_FRAME_LOCAL_NED,
                            POSITION_VELOCITY_MASK, p, v, time_boot_ms, yaw)


def command_long(target_system: int, target_component: int, command: int,
                 params: Sequence[float] = (), *, confirmation: int = 0) -> Message:
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    if len(p) != 7:
        raise MavlinkError("COMMAND_LONG takes at most 7 params")
    return mav2.MAVLink_command_long_message(target_system, target_component, command,
                                             confirmation & 0xFF, *p)


def set_mode_command(target_system: int, target_component: int, mode: str, **kw: Any) -> Message:
    """MAV_CMD_DO_SET_MODE to ArduSub ``mode`` (e.g. ``"GUIDED"``)."""
    return command_long(target_system, target_component, mav2.MAV_CMD_DO_SET_MODE,
                        (mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode_number(mode)), **kw)


def arm_command(target_system: int, target_component: int, arm: bool, *, force: bool = False,
                **kw: Any) -> Message:
    """MAV_CMD_COMPONENT_ARM_DISARM (param1 1 = arm, 0 = disarm; param2 21196 = force)."""
    return command_long(target_system, target_component, mav2.MAV_CMD_COMPONENT_ARM_DISARM,
                        (1.0 if arm else 0.0, ARM_FORCE_MAGIC if force else 0.0), **kw)


def message_interval_command(target_system: int, target_component: int, message_id: int,
                             interval_s: float | None, **kw: Any) -> Message:
    """MAV_CMD_SET_MESSAGE_INTERVAL: send ``message_id`` every ``interval_s`` [s] (None = stop)."""
    interval_us = -1.0 if interval_s is None else float(round(interval_s * 1e6))
    if interval_s is not None and not (math.isfinite(interval_s) and interval_s > 0):
        raise MavlinkError(f"message interval must be a positive number of seconds, got {interval_s}")
    return command_long(target_system, target_component, mav2.MAV_CMD_SET_MESSAGE_INTERVAL,
                        (float(message_id), interval_us), **kw)


def request_message_command(target_system: int, target_component: int, message_id: int,
                            **kw: Any) -> Message:
    """MAV_CMD_REQUEST_MESSAGE: send ``message_id`` once (e.g. GPS_GLOBAL_ORIGIN, 49)."""
    return command_long(target_system, target_component, mav2.MAV_CMD_REQUEST_MESSAGE,
                        (float(message_id),), **kw)


# --------------------------------------------------------------------------- EKF origin


def set_gps_global_origin(target_system: int, latitude: float, longitude: float, altitude: float,
                          time_usec: int = 0) -> Message:
    """SET_GPS_GLOBAL_ORIGIN: give a vehicle without one its EKF origin [deg, deg, m AMSL]."""
    if not (math.isfinite(latitude) and -90.0 <= latitude <= 90.0
            and math.isfinite(longitude) and -180.0 <= longitude <= 180.0 and math.isfinite(altitude)):
        raise MavlinkError(f"origin must be latitude in [-90, 90], longitude in [-180, 180] [deg] and "
                           f"a finite altitude [m], got {latitude}, {longitude}, {altitude}")
    return mav2.MAVLink_set_gps_global_origin_message(
        target_system, int(round(latitude * 1e7)), int(round(longitude * 1e7)),
        int(round(altitude * 1000)), int(time_usec))


def parse_gps_global_origin(msg: Message) -> tuple[float, float, float]:
    """Latitude, longitude [deg] and altitude [m] of a GPS_GLOBAL_ORIGIN (or
    SET_GPS_GLOBAL_ORIGIN)."""
    return float(msg.latitude) * 1e-7, float(msg.longitude) * 1e-7, float(msg.altitude) * 1e-3


# --------------------------------------------------------------------------- parameters


def param_request_read(target_system: int, target_component: int, name: str) -> Message:
    """PARAM_REQUEST_READ of parameter ``name`` (answered by PARAM_VALUE)."""
    return mav2.MAVLink_param_request_read_message(target_system, target_component,
                                                   name.encode("ascii")[:16], -1)


def param_set(target_system: int, target_component: int, name: str, value: float) -> Message:
    """PARAM_SET of the REAL32 parameter ``name`` (answered by PARAM_VALUE)."""
    return mav2.MAVLink_param_set_message(target_system, target_component, name.encode("ascii")[:16],
                                          float(value), mav2.MAV_PARAM_TYPE_REAL32)


# --------------------------------------------------------------------------- status text


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: int
    text: str
    chunk_id: int  # 0: the whole text in one message
    chunk_seq: int
    last_chunk: bool  # shorter than 50 characters: the text ends here


def parse_statustext(msg: Message) -> StatusText:
    raw = msg.text
    if isinstance(raw, bytes):
        raw = raw.decode("utf-8", errors="replace")
    text = str(raw).split("\x00", 1)[0]
    return StatusText(int(msg.severity), text, int(getattr(msg, "id", 0)),
                      int(getattr(msg, "chunk_seq", 0)), len(text) < 50)


# --------------------------------------------------------------------------- motor outputs and DVL


def parse_servo_output_raw(msg: Message) -> tuple[int, ...] | None:
    """The PWM outputs [us] of a SERVO_OUTPUT_RAW, servo1 first (servo9..16 when the MAVLink 2
    extension is present), trailing unused (0) outputs dropped; None when no output is in use or
    a value is not an integer in [0, 65535]. The one reader of the message."""
    vals: list[int] = []
    for i in range(1, 17):
        x = getattr(msg, f"servo{i}_raw", None)
        if x is None:
            break
        if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x <= 65535:
            return None
        vals.append(x)
    while vals and vals[-1] == 0:
        vals.pop()
    return tuple(vals) if vals else None


def parse_dvl_water_track(msg: Message) -> tuple[float, float, float] | None:
    """The body-frame water velocity [m/s] of a DEBUG_VECT ``DVL_WATER``; None for another
    DEBUG_VECT; MavlinkError if it is not finite."""
    if msg.get_type() != "DEBUG_VECT" or param_id(msg.name) != DVL_WATER_TRACK_NAME:
        return None
    return finite3("water track", (msg.x, msg.y, msg.z))


# --------------------------------------------------------------------------- DVL to the autopilot
#: The DVL client's component id when it feeds the autopilot (MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY)
DVL_COMPONENT = mav2.MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY  # 197


def vision_position_delta(time_usec: int, time_delta_usec: int, angle_delta: Sequence[float],
                          position_delta: Sequence[float], confidence: float) -> Message:
    """VISION_POSITION_DELTA: what ArduPilot's AP_VisualOdom takes from a DVL (VISO_TYPE = MAVLink):
    ``position_delta`` [m] and ``angle_delta`` [rad] in the body frame since the previous one,
    ``confidence`` [%]."""
    return mav2.MAVLink_vision_position_delta_message(
        int(time_usec), int(time_delta_usec), [float(x) for x in finite3("angle_delta", angle_delta)],
        [float(x) for x in finite3("position_delta", position_delta)], float(confidence))


def distance_sensor(time_boot_ms: int, distance_cm: int, *, min_cm: int = 5, max_cm: int = 5000) -> Message:
    """DISTANCE_SENSOR pointing down (MAV_SENSOR_ROTATION_PITCH_270): a DVL's altitude [cm] as the
    rangefinder ArduSub reads with RNGFND1_TYPE = MAVLink."""
    return mav2.MAVLink_distance_sensor_message(
        int(time_boot_ms) & 0xFFFFFFFF, int(min_cm), int(max_cm), int(distance_cm),
        mav2.MAV_DISTANCE_SENSOR_ULTRASOUND, 0, mav2.MAV_SENSOR_ROTATION_PITCH_270, 0)
