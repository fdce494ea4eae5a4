"""The vehicle's side of MAVLink (docs/ICD.md, "MAVLink"; docs/conformance.md): what an ArduSub vehicle
(the simulator's :mod:`sim.emulator`) sends (heartbeat, acks, telemetry, parameters, home, mission,
FTP refusals, motor outputs, DVL) and the parsers of what a companion computer sends it. Pure builders
and parsers (no IO).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from protocol.frames import ned_to_geodetic
from protocol.mavlink.ardusub import (
    ARDUSUB_SW_VERSION,
    BODY_FRAMES,
    DVL_WATER_TRACK_NAME,
    FRESH_WATER,
    P_ATM,
    VELOCITY_FRAMES,
    VELOCITY_ONLY_MASK,
    YAW_IGNORE,
    YAW_RATE_IGNORE,
    ardusub_posvel_mask,
    ardusub_velocity_mask,
    base_mode,
    mode_number,
    pressure_from_depth,
    rotate_body_to_ned,
)
from protocol.mavlink.link import MavlinkError, Message, finite3, mav2

# --------------------------------------------------------------------------- heartbeat


def vehicle_heartbeat(mode: str, armed: bool) -> Message:
    """The HEARTBEAT an ArduSub vehicle sends in ``mode``."""
    status = mav2.MAV_STATE_ACTIVE if armed else mav2.MAV_STATE_STANDBY
    return mav2.MAVLink_heartbeat_message(
        mav2.MAV_TYPE_SUBMARINE, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode(mode, armed),
        mode_number(mode), status, 3)


# --------------------------------------------------------------------------- commands


@dataclass(frozen=True, slots=True)
class Command:
    """A COMMAND_LONG: command id, its seven params, target and confirmation count."""

    command: int
    params: tuple[float, ...]
    target_system: int
    target_component: int
    confirmation: int = 0


def parse_command(msg: Message) -> Command:
    if msg.get_type() != "COMMAND_LONG":
        raise MavlinkError(f"not a COMMAND_LONG: {msg.get_type()}")
    params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
    return Command(int(msg.command), tuple(float(p) for p in params), int(msg.target_system),
                   int(msg.target_component), int(msg.confirmation))


def command_ack(command: int, result: int, target_system: int = 0, target_component: int = 0) -> Message:
    return mav2.MAVLink_command_ack_message(command, result, 0, 0, target_system, target_component)


# --------------------------------------------------------------------------- setpoints


@dataclass(frozen=True, slots=True)
class VelocityTarget:
    """A SET_POSITION_TARGET_LOCAL_NED that ArduSub obeys as a velocity target.

    ``velocity`` [m/s] as sent (body frames: forward, right, down); ``yaw`` [rad] and
    ``yaw_rate`` [rad/s] when the type mask gives them; ``yaw_relative`` for BODY_OFFSET_NED;
    ``position`` [m] as sent for a position + velocity target (:func:`parse_guided_target`), else None.
    """

    frame: int
    velocity: tuple[float, float, float]
    yaw: float | None = None
    yaw_rate: float | None = None
    position: tuple[float, float, float] | None = None

    @property
    def body(self) -> bool:
        return self.frame in BODY_FRAMES

    @property
    def yaw_relative(self) -> bool:
        return self.frame == mav2.MAV_FRAME_BODY_OFFSET_NED

    def velocity_ned(self, heading: float) -> tuple[float, float, float]:
        """The velocity [m/s] north, east, down for a vehicle heading ``heading`` [rad]."""
        return rotate_body_to_ned(self.velocity, heading) if self.body else self.velocity


def parse_velocity_target(msg: Message, _posvel: bool = False) -> VelocityTarget:
    """The velocity target of a SET_POSITION_TARGET_LOCAL_NED as ArduSub reads it; MavlinkError
    when ArduSub would not treat it as one (frame, type mask) or a used field is not finite."""
    if msg.get_type() != "SET_POSITION_TARGET_LOCAL_NED":
        raise MavlinkError(f"not a SET_POSITION_TARGET_LOCAL_NED: {msg.get_type()}")
    frame = int(msg.coordinate_frame)
    if frame not in VELOCITY_FRAMES:
        raise MavlinkError(f"frame {frame} is not one ArduSub accepts ({sorted(VELOCITY_FRAMES)})")
    mask = int(msg.type_mask)
    if not (ardusub_velocity_mask(mask) or (_posvel and ardusub_posvel_mask(mask))):
        raise MavlinkError(f"type_mask {mask} is not a velocity target (position and acceleration "
                           f"ignored, velocity used; e.g. {VELOCITY_ONLY_MASK})")
    v = finite3("velocity", (msg.vx, msg.vy, msg.vz))
    yaw = None if mask & YAW_IGNORE else float(msg.yaw)
    rate = None if mask & YAW_RATE_IGNORE else float(msg.yaw_rate)
    if (yaw is not None and not math.isfinite(yaw)) or (rate is not None and not math.isfinite(rate)):
        raise MavlinkError(f"yaw/yaw_rate must be finite, got {yaw}, {rate}")
    return VelocityTarget(frame, v, yaw, rate)


def parse_guided_target(msg: Message) -> VelocityTarget:
    """A velocity target (:func:`parse_velocity_target`) or, for a position + velocity type mask
    (:func:`ardusub_posvel_mask`), the same with its ``position``; MavlinkError for anything else
    (e.g. position only, which ArduSub flies as a waypoint and the simulator does not take)."""
    if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and ardusub_posvel_mask(int(msg.type_mask)) \
            and int(msg.coordinate_frame) in VELOCITY_FRAMES:
        pos = finite3("position", (msg.x, msg.y, msg.z))
        t = parse_velocity_target(msg, _posvel=True)
        return VelocityTarget(t.frame, t.velocity, t.yaw, t.yaw_rate, pos)
    return parse_velocity_target(msg)


# --------------------------------------------------------------------------- parameters


def typed_param_value(name: str, value: float, param_type: int, index: int, count: int) -> Message:
    """PARAM_VALUE with ArduPilot's own param_type (INT8/INT16/INT32/REAL32; the value is always
    carried as a float, MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)."""
    return mav2.MAVLink_param_value_message(name.encode("ascii")[:16], float(value), int(param_type),
                                            int(count), int(index))


# --------------------------------------------------------------------------- status text and EKF origin


def statustext(severity: int, text: str, *, chunk_id: int = 0, chunk_seq: int = 0) -> Message:
    """STATUSTEXT ``text`` (at most 50 characters per chunk) of ``severity`` (MAV_SEVERITY)."""
    return mav2.MAVLink_statustext_message(int(severity), text.encode("utf-8")[:50], chunk_id,
                                           chunk_seq)


def gps_global_origin(latitude: float, longitude: float, altitude: float, time_usec: int = 0) -> Message:
    """GPS_GLOBAL_ORIGIN: the EKF origin, latitude/longitude [deg], altitude [m] AMSL."""
    return mav2.MAVLink_gps_global_origin_message(int(round(latitude * 1e7)), int(round(longitude * 1e7)),
                                                  int(round(altitude * 1000)), int(time_usec))


# --------------------------------------------------------------------------- telemetry


def ned_to_latlon(origin: tuple[float, float], north: float, east: float) -> tuple[float, float]:
    """Latitude, longitude [deg] of a point ``north``, ``east`` [m] from ``origin`` [deg]
    (:func:`protocol.frames.ned_to_geodetic`)."""
    lat, lon, _ = ned_to_geodetic(north, east, 0.0, origin[0], origin[1])
    return lat, lon


def local_position_ned(time_boot_ms: int, pos: Sequence[float], vel: Sequence[float]) -> Message:
    """LOCAL_POSITION_NED: position [m] and velocity over ground [m/s], north-east-down."""
    return mav2.MAVLink_local_position_ned_message(int(time_boot_ms) & 0xFFFFFFFF, *map(float, pos),
                                                   *map(float, vel))


def attitude(time_boot_ms: int, roll: float, pitch: float, yaw: float,
             rates: Sequence[float] = (0.0, 0.0, 0.0)) -> Message:
    """ATTITUDE: roll, pitch, yaw [rad] and their rates [rad/s]."""
    return mav2.MAVLink_attitude_message(int(time_boot_ms) & 0xFFFFFFFF, roll, pitch, yaw,
                                         *map(float, rates))


def scaled_pressure2(time_boot_ms: int, depth: float, density: float = FRESH_WATER,
                     temperature_c: float = 15.0) -> Message:
    """SCALED_PRESSURE2 (ArduSub's external depth sensor) at ``depth`` [m]."""
    p = pressure_from_depth(depth, density)
    return mav2.MAVLink_scaled_pressure2_message(int(time_boot_ms) & 0xFFFFFFFF, p, p - P_ATM / 100.0,
                                                 int(round(temperature_c * 100)))


def vfr_hud(water_speed: float, ground_speed: float, heading_deg: float, throttle_pct: float,
            alt: float, climb: float) -> Message:
    """VFR_HUD: speed through the water as airspeed [m/s], over ground [m/s], heading [deg]."""
    return mav2.MAVLink_vfr_hud_message(water_speed, ground_speed, int(round(heading_deg)) % 360,
                                        max(0, min(100, int(round(throttle_pct)))), alt, climb)


def global_position_int(time_boot_ms: int, origin: tuple[float, float], pos: Sequence[float],
                        vel: Sequence[float], heading_deg: float) -> Message:
    """GLOBAL_POSITION_INT from the NED position [m] relative to ``origin`` (lat, lon) [deg]
    at the surface; altitude = -depth."""
    lat, lon = ned_to_latlon(origin, pos[0], pos[1])
    alt_mm = int(round(-pos[2] * 1000))
    return mav2.MAVLink_global_position_int_message(
        int(time_boot_ms) & 0xFFFFFFFF, int(round(lat * 1e7)), int(round(lon * 1e7)), alt_mm, alt_mm,
        *(int(round(v * 100)) for v in vel), int(round(heading_deg * 100)) % 36000)


def vehicle_sys_status(present: int, enabled: int, health: int, *, voltage_v: float = 16.0,
                       load_pct: float = 10.0, battery_pct: int = 100) -> Message:
    """SYS_STATUS with the given MAV_SYS_STATUS_SENSOR bit sets (see sim.emulator)."""
    return mav2.MAVLink_sys_status_message(
        int(present), int(enabled), int(health), int(load_pct * 10), int(voltage_v * 1000), 0,
        int(battery_pct), 0, 0, 0, 0, 0, 0)


def autopilot_version(capabilities: int, flight_sw_version: int = ARDUSUB_SW_VERSION, *,
                      custom_version: bytes = b"", uid2: bytes = b"") -> Message:
    """AUTOPILOT_VERSION (``custom_version``: 8 bytes, ArduPilot puts its git hash there)."""
    cv = list(custom_version[:8].ljust(8, b"\0"))
    u2 = list(uid2[:18].ljust(18, b"\0"))
    return mav2.MAVLink_autopilot_version_message(int(capabilities), int(flight_sw_version), 0, 0, 0, cv,
                                                  [0] * 8, [0] * 8, 0, 0, 0, u2)


def home_position(lat_lon: tuple[float, float], alt_m: float, local: Sequence[float],
                  time_usec: int) -> Message:
    """HOME_POSITION: ``lat_lon`` [deg], altitude [m] (AMSL), ``local`` NED [m] from the origin;
    q NaN as ArduPilot sends it."""
    nan = float("nan")
    return mav2.MAVLink_home_position_message(
        int(round(lat_lon[0] * 1e7)), int(round(lat_lon[1] * 1e7)), int(round(alt_m * 1000)),
        float(local[0]), float(local[1]), float(local[2]), [nan] * 4, 0.0, 0.0, 0.0, int(time_usec))


# --------------------------------------------------------------------------- mission (home only)


def mission_count(target_system: int, target_component: int, count: int, mission_type: int = 0) -> Message:
    return mav2.MAVLink_mission_count_message(target_system, target_component, int(count), int(mission_type))


def mission_ack(target_system: int, target_component: int, result: int, mission_type: int = 0) -> Message:
    return mav2.MAVLink_mission_ack_message(target_system, target_component, int(result), int(mission_type))


def home_mission_item_int(target_system: int, target_component: int, lat_lon: tuple[float, float],
                          alt_m: float) -> Message:
    """Mission item 0 as ArduPilot sends it: home, MAV_CMD_NAV_WAYPOINT in MAV_FRAME_GLOBAL
    (absolute altitude [m])."""
    return mav2.MAVLink_mission_item_int_message(
        target_system, target_component, 0, mav2.MAV_FRAME_GLOBAL, mav2.MAV_CMD_NAV_WAYPOINT, 0, 1,
        0.0, 0.0, 0.0, 0.0, int(round(lat_lon[0] * 1e7)), int(round(lat_lon[1] * 1e7)), float(alt_m), 0)


def home_mission_item(target_system: int, target_component: int, lat_lon: tuple[float, float],
                      alt_m: float) -> Message:
    """The same item as a (float) MISSION_ITEM, the answer to the older MISSION_REQUEST."""
    return mav2.MAVLink_mission_item_message(
        target_system, target_component, 0, mav2.MAV_FRAME_GLOBAL, mav2.MAV_CMD_NAV_WAYPOINT, 0, 1,
        0.0, 0.0, 0.0, 0.0, float(lat_lon[0]), float(lat_lon[1]), float(alt_m), 0)


# --------------------------------------------------------------------------- FTP
# MAVLink FTP (FILE_TRANSFER_PROTOCOL): the simulator serves no files; it answers every request
# at once (NAK, or ACK for TerminateSession/ResetSessions) so that a ground station that tries
# FTP anyway (MAVProxy's parameter download) falls back to the parameter protocol at once.
FTP_OP_TERMINATE_SESSION = 1
FTP_OP_RESET_SESSIONS = 2
FTP_OP_ACK = 128
FTP_OP_NAK = 129
FTP_ERR_UNKNOWN_COMMAND = 7
_FTP_HEADER = 12  # seq u16, session, opcode, size, req_opcode, burst_complete, padding, offset u32


def ftp_reply(msg: Message) -> Message | None:
    """The answer of a vehicle without files to a FILE_TRANSFER_PROTOCOL request (None when the
    payload is too short to be one)."""
    payload = bytes(msg.payload)
    if len(payload) < _FTP_HEADER:
        return None
    seq = payload[0] | (payload[1] << 8)
    session, opcode = payload[2], payload[3]
    if opcode in (FTP_OP_ACK, FTP_OP_NAK):  # a reply, not a request
        return None
    ack = opcode in (FTP_OP_TERMINATE_SESSION, FTP_OP_RESET_SESSIONS)
    nxt = (seq + 1) & 0xFFFF
    head = bytes([nxt & 0xFF, nxt >> 8, session, FTP_OP_ACK if ack else FTP_OP_NAK, 0 if ack else 1, opcode,
                  0, 0, 0, 0, 0, 0])
    body = head + (b"" if ack else bytes([FTP_ERR_UNKNOWN_COMMAND]))
    return mav2.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                       list(body.ljust(251, b"\0")))


# --------------------------------------------------------------------------- motor outputs and DVL


def servo_output_raw(time_usec: int, pwm: Sequence[int], port: int = 0) -> Message:
    """SERVO_OUTPUT_RAW of up to 16 PWMs [us] (missing channels 0)."""
    if len(pwm) > 16:
        raise MavlinkError(f"SERVO_OUTPUT_RAW has 16 channels, got {len(pwm)} PWMs")
    ch = [max(0, min(65535, int(p))) for p in pwm] + [0] * (16 - len(pwm))
    return mav2.MAVLink_servo_output_raw_message(int(time_usec) & 0xFFFFFFFF, int(port), *ch)


def dvl_water_track(time_usec: int, v_body: Sequence[float]) -> Message:
    """The project's DVL water-track message (DEBUG_VECT ``DVL_WATER``): the velocity through the
    water [m/s] in the body frame (forward, right, down)."""
    x, y, z = finite3("water track", v_body)
    return mav2.MAVLink_debug_vect_message(DVL_WATER_TRACK_NAME.encode(), int(time_usec), x, y, z)


def ekf_status_report(flags: int, velocity: float, pos_horiz: float, pos_vert: float, compass: float,
                      terrain: float = 0.0) -> Message:
    """EKF_STATUS_REPORT as ArduPilot's EKF3 sends it: ``flags`` EKF_STATUS_FLAGS, the other fields
    the square roots of its innovation test ratios (0 agrees, 1 the gate)."""
    vals = (velocity, pos_horiz, pos_vert, compass, terrain)
    if not all(math.isfinite(v) and v >= 0.0 for v in vals):
        raise MavlinkError(f"EKF_STATUS_REPORT ratios must be finite and >= 0, got {vals}")
    return mav2.MAVLink_ekf_status_report_message(int(flags) & 0xFFFF, *map(float, vals), 0.0)
