"""ArduSub's MAVLink behaviour as the simulator answers it, sans IO: modes, arming, parameters,
GUIDED velocity and position + velocity targets, the GCS failsafe, telemetry streams, STATUSTEXT,
on several links.

A parsed message and ``now`` in, the messages to send per link and the world's commands out; no
sockets, no clock (the links are :mod:`sim.loop`'s). What it answers, compared with ArduSub SITL
answer by answer, is docs/conformance.md.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from protocol.mavlink import ardusub as ml_sub
from protocol.mavlink import link as ml_link
from protocol.mavlink import vehicle as ml_veh
from sim.hydro import PosVelTarget
from sim.world import World

mav2 = ml_link.mav2

#: What to send: one list of messages per link, in link order.
Outbox = list[list[ml_link.Message]]

#: Default stream intervals [s] before anyone asks (ArduSub streams at its SRx_ rates).
DEFAULT_INTERVALS: dict[int, float] = {
    ml_sub.TELEMETRY["LOCAL_POSITION_NED"]: 0.1,
    ml_sub.TELEMETRY["ATTITUDE"]: 0.1,
    ml_sub.TELEMETRY["SCALED_PRESSURE2"]: 0.2,
    ml_sub.TELEMETRY["SYS_STATUS"]: 1.0,
    ml_sub.TELEMETRY["VFR_HUD"]: 0.25,
    ml_sub.TELEMETRY["GLOBAL_POSITION_INT"]: 0.2,
    ml_sub.SERVO_OUTPUT_RAW: 0.5,
    mav2.MAVLINK_MSG_ID_EKF_STATUS_REPORT: 0.33,  # ArduSub SITL: about 3 Hz unasked (SRx_EXTRA3)
}
#: REQUEST_DATA_STREAM stream id -> messages (ArduPilot's grouping).
DATA_STREAMS: dict[int, tuple[int, ...]] = {
    mav2.MAV_DATA_STREAM_RAW_SENSORS: (ml_sub.TELEMETRY["SCALED_PRESSURE2"],),
    mav2.MAV_DATA_STREAM_EXTENDED_STATUS: (ml_sub.TELEMETRY["SYS_STATUS"],),
    mav2.MAV_DATA_STREAM_POSITION: (ml_sub.TELEMETRY["LOCAL_POSITION_NED"],
                                    ml_sub.TELEMETRY["GLOBAL_POSITION_INT"]),
    mav2.MAV_DATA_STREAM_EXTRA1: (ml_sub.TELEMETRY["ATTITUDE"],),
    mav2.MAV_DATA_STREAM_EXTRA2: (ml_sub.TELEMETRY["VFR_HUD"],),
    mav2.MAV_DATA_STREAM_EXTRA3: (mav2.MAVLINK_MSG_ID_EKF_STATUS_REPORT,),
    mav2.MAV_DATA_STREAM_RC_CHANNELS: (ml_sub.SERVO_OUTPUT_RAW,),
}
MIN_INTERVAL = 0.01  # [s] fastest stream (the loop runs at 50 Hz, so 20 ms in practice)
HEARTBEAT_PERIOD = 1.0  # [s]
#: EKF_STATUS_REPORT: this vehicle navigates on its true position (as ArduSub on GPS), so its EKF is
#: healthy constants: the flags and test ratios ArduSub SITL reported on GPS at rest, and before the
#: EKF is ready the constant-position mode it reports at boot (flags 167, read off the real SITL)
EKF_FLAGS_READY = 1 | 2 | 4 | 8 | 16 | 32 | 256 | 512  # attitude, velocities, positions, predicted
EKF_FLAGS_BOOT = 1 | 2 | 4 | 32 | 128  # ... and constant-position mode: no horizontal position
EKF_RATIOS = (0.0, 0.01, 0.05, 0.008)  # velocity, horizontal position, vertical position, compass


# --------------------------------------------------------------------------- ArduSub's tables
#: The parameters a companion computer or ground station reads, with the defaults and
#: PARAM_VALUE types of ArduSub 4.7.0-dev SITL with ArduPilot's sub.parm (read off the real
#: SITL, docs/conformance.md). MAV_SYSID is refused by PARAM_SET (ArduSub applies it at reboot).
ARDUSUB_PARAMS: dict[str, tuple[float, int]] = {
    "MAV_SYSID": (1.0, ml_sub.PARAM_INT16),
    "MAV_GCS_SYSID": (255.0, ml_sub.PARAM_INT16),
    "FRAME_CONFIG": (1.0, ml_sub.PARAM_INT8),  # vectored (BlueROV2)
    "ARMING_CHECK": (448.0, ml_sub.PARAM_INT32),
    "FS_GCS_ENABLE": (2.0, ml_sub.PARAM_INT8),  # 0 off, 1 warn, 2 disarm, 3 depth hold, 4 surface
    "FS_GCS_TIMEOUT": (5.0, ml_sub.PARAM_REAL32),  # [s]
    "FS_PILOT_INPUT": (2.0, ml_sub.PARAM_INT8),
    "FS_PILOT_TIMEOUT": (3.0, ml_sub.PARAM_REAL32),  # [s]
    "FS_EKF_ACTION": (0.0, ml_sub.PARAM_INT8),
    "FS_EKF_THRESH": (0.8, ml_sub.PARAM_REAL32),
    "EK3_SRC1_POSXY": (3.0, ml_sub.PARAM_INT8),  # 3 GPS (6: external navigation, a DVL)
    "EK3_SRC1_VELXY": (3.0, ml_sub.PARAM_INT8),
    "FS_LEAK_ENABLE": (1.0, ml_sub.PARAM_INT8),
    "FS_PRESS_ENABLE": (0.0, ml_sub.PARAM_INT8),
    "FS_TEMP_ENABLE": (0.0, ml_sub.PARAM_INT8),
    "FS_TERRAIN_ENAB": (0.0, ml_sub.PARAM_INT8),
    "FS_THR_ENABLE": (0.0, ml_sub.PARAM_INT8),
    "FS_CRASH_CHECK": (0.0, ml_sub.PARAM_INT8),
    "WPNAV_SPEED": (100.0, ml_sub.PARAM_REAL32),  # [cm/s]
    "WPNAV_SPEED_UP": (250.0, ml_sub.PARAM_REAL32),
    "WPNAV_SPEED_DN": (150.0, ml_sub.PARAM_REAL32),
    "WPNAV_ACCEL": (250.0, ml_sub.PARAM_REAL32),  # [cm/s^2]
    "WPNAV_ACCEL_Z": (100.0, ml_sub.PARAM_REAL32),
    "WPNAV_RADIUS": (200.0, ml_sub.PARAM_REAL32),  # [cm]
    "PSC_POSXY_P": (2.5, ml_sub.PARAM_REAL32),
    "PSC_POSZ_P": (3.0, ml_sub.PARAM_REAL32),
    "PSC_VELXY_P": (5.0, ml_sub.PARAM_REAL32),
    "PSC_VELXY_I": (0.5, ml_sub.PARAM_REAL32),
    "PSC_VELXY_D": (0.8, ml_sub.PARAM_REAL32),
    "PSC_VELXY_IMAX": (1000.0, ml_sub.PARAM_REAL32),
    "PSC_VELZ_P": (8.0, ml_sub.PARAM_REAL32),
    "PSC_ACCZ_P": (2.0, ml_sub.PARAM_REAL32),
    "PSC_ACCZ_I": (4.0, ml_sub.PARAM_REAL32),
    "PSC_JERK_XY": (5.0, ml_sub.PARAM_REAL32),
    "PSC_JERK_Z": (8.0, ml_sub.PARAM_REAL32),
    "PILOT_SPEED": (200.0, ml_sub.PARAM_INT16),  # [cm/s]
    "PILOT_SPEED_UP": (200.0, ml_sub.PARAM_INT16),
    "PILOT_SPEED_DN": (0.0, ml_sub.PARAM_INT16),
    "PILOT_ACCEL_Z": (200.0, ml_sub.PARAM_INT16),
    "ATC_SLEW_YAW": (6000.0, ml_sub.PARAM_REAL32),  # [cdeg/s] how fast a yaw target is approached
    "SURFACE_DEPTH": (-10.0, ml_sub.PARAM_REAL32),  # [cm]
    "BARO_SPEC_GRAV": (1.0, ml_sub.PARAM_REAL32),  # fresh water
    "MIS_TOTAL": (0.0, ml_sub.PARAM_INT16),  # mission items stored (1 once home is set)
}
READ_ONLY_PARAMS = frozenset({"MAV_SYSID", "MIS_TOTAL"})
_INT_RANGE = {ml_sub.PARAM_INT8: (-128, 127), ml_sub.PARAM_INT16: (-32768, 32767),
              ml_sub.PARAM_INT32: (-(2**31), 2**31 - 1)}

#: ArduSub modes that need a position estimate (Mode::requires_GPS()).
POSITION_MODES = frozenset({"GUIDED", "AUTO", "POSHOLD", "CIRCLE"})
_XY_MODES = frozenset({"GUIDED", "AUTO", "POSHOLD", "CIRCLE"})
_Z_MODES = _XY_MODES | {"ALT_HOLD", "SURFTRAK", "SURFACE"}
#: GCS failsafe actions (FS_GCS_ENABLE, ArduSub/defines.h).
FS_GCS_DISABLED, FS_GCS_WARN_ONLY, FS_GCS_DISARM, FS_GCS_HOLD, FS_GCS_SURFACE = range(5)
GCS_WARN_PERIOD = 30.0  # [s] ArduSub repeats "MYGCS: n, heartbeat lost" at most this often

_S = mav2
#: SYS_STATUS sensor bits: what this vehicle has (a subset of what ArduSub SITL reports: no
#: rangefinder, RC receiver or logging); the geofence bit is present and healthy (no breach)
#: as in ArduSub, so that a ground station does not read a fence breach.


def _bits(*names: str) -> int:
    out = 0
    for n in names:
        out |= int(getattr(_S, "MAV_SYS_STATUS_" + n))
    return out


SENSORS_PRESENT = _bits("SENSOR_3D_GYRO", "SENSOR_3D_ACCEL", "SENSOR_3D_MAG", "SENSOR_ABSOLUTE_PRESSURE",
                        "SENSOR_ANGULAR_RATE_CONTROL", "SENSOR_ATTITUDE_STABILIZATION", "SENSOR_YAW_POSITION",
                        "SENSOR_Z_ALTITUDE_CONTROL", "SENSOR_XY_POSITION_CONTROL", "SENSOR_MOTOR_OUTPUTS",
                        "GEOFENCE", "AHRS", "SENSOR_BATTERY", "PREARM_CHECK")
_CONTROL_BITS = _bits("SENSOR_Z_ALTITUDE_CONTROL", "SENSOR_XY_POSITION_CONTROL")
SENSORS_ENABLED_ALWAYS = SENSORS_PRESENT & ~(_CONTROL_BITS | _bits("GEOFENCE", "AHRS"))
_NEED_EKF = _S.MAV_SYS_STATUS_AHRS | _S.MAV_SYS_STATUS_PREARM_CHECK
#: AUTOPILOT_VERSION.capabilities: ArduSub's (63975) without what this vehicle does not answer
#: (MAVLink FTP, compass calibration, flight termination).
CAPABILITIES = 63975 & ~(_S.MAV_PROTOCOL_CAPABILITY_FTP | _S.MAV_PROTOCOL_CAPABILITY_COMPASS_CALIBRATION
                         | _S.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION)
#: The first line of ArduSub's banner, with the simulator's name where ArduSub has its git hash.
BANNER = "ArduSub V4.7.0-dev (uuvsim)"
#: Mission types answered: the mission (item 0 is home), and empty fence and rally lists.
_MISSION_TYPES = (_S.MAV_MISSION_TYPE_MISSION, _S.MAV_MISSION_TYPE_FENCE, _S.MAV_MISSION_TYPE_RALLY)
#: Messages MAV_CMD_REQUEST_MESSAGE can ask for besides the telemetry streams.
_ON_REQUEST = frozenset({_S.MAVLINK_MSG_ID_HEARTBEAT, _S.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                         _S.MAVLINK_MSG_ID_HOME_POSITION, _S.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN})


@dataclass(slots=True, eq=False)
class LinkState:
    """What the vehicle keeps for one of its links, as for one of ArduSub's serial ports (a
    GCS_MAVLINK channel): its own stream intervals [s] and due times (ArduPilot keeps SRx_ rates
    and SET_MESSAGE_INTERVAL per channel), what it received, and the messages for it not yet
    handed out."""

    intervals: dict[int, float] = field(default_factory=dict)
    next_due: dict[int, float] = field(default_factory=dict)
    counts: Counter[str] = field(default_factory=Counter)
    outbox: list[ml_link.Message] = field(default_factory=list)


def default_params(system_id: int, max_speed: float | None = None) -> dict[str, float]:
    """ArduSub's values of :data:`ARDUSUB_PARAMS` (``MAV_SYSID`` = ``system_id``).

    ``max_speed`` is accepted for compatibility and unused: the simulated vehicle's speed limit
    is the scenario's ``[vehicle] max_speed`` through the water, not WPNAV_SPEED."""
    out = {k: v for k, (v, _t) in ARDUSUB_PARAMS.items()}
    out["MAV_SYSID"] = float(system_id)
    return out


class ArduSub:
    """ArduSub's MAVLink behaviour on ``links`` links (ArduSub's serial ports; the first is the
    companion's), sans IO: :meth:`handle` takes a parsed message, :meth:`update` and :meth:`due`
    the passing of time; each returns what to send, one list of messages per link, in link order
    (:data:`Outbox`). ``now`` is sim time [s] since boot, always an argument. The world is read
    (for telemetry) and never stepped here: what it should do is :meth:`command`,
    :meth:`engaged` and :attr:`yaw`.

    ``ekf_delay`` [s]: until then the vehicle has no position estimate (as ArduSub's EKF for
    its first ~30-40 s): GUIDED is refused, no home is set. ``origin`` [deg] is the local
    frame's origin (the EKF origin), ``origin_alt`` [m] its altitude.
    """

    def __init__(self, world: World, *, links: int = 1, system_id: int = ml_link.VEHICLE_SYSTEM,
                 component_id: int = ml_link.VEHICLE_COMPONENT, origin: tuple[float, float] = (47.0, 8.0),
                 ekf_delay: float = 0.0, origin_alt: float = 0.0) -> None:
        if not (math.isfinite(ekf_delay) and ekf_delay >= 0.0):
            raise ValueError(f"ekf_delay must be a number of seconds >= 0, got {ekf_delay}")
        if links < 1:
            raise ValueError("ArduSub needs at least one link")
        self.world = world
        self.system_id = system_id
        self.component_id = component_id
        self.origin = origin
        self.origin_alt = float(origin_alt)
        self.ekf_delay = float(ekf_delay)
        self.ekf_ready = False  # set by update() once now >= ekf_delay
        self.mode = "MANUAL"
        self.armed = False
        self.setpoint = np.zeros(3)  # NED [m/s] through the water
        self.setpoint_time = -math.inf  # [s] sim time of the last accepted setpoint
        # [m] NED, the map's dimension: the position of the last target when it was a position +
        # velocity target (ArduSub's guided_set_destination_posvel), else None
        self.position_target: np.ndarray | None = None
        self.targets = 0  # position + velocity targets accepted (each a new one for the autopilot)
        self.yaw_target: float | None = None  # [rad] given by the last velocity target
        self.yaw_rate_target: float | None = None  # [rad/s]
        self.params = default_params(system_id)
        self.param_types = {k: t for k, (_v, t) in ARDUSUB_PARAMS.items()}
        self.streams: dict[int, float] = dict(DEFAULT_INTERVALS)  # what can stream, default interval [s]
        if world.dvl.rate_hz > 0.0:
            self.streams[ml_sub.DEBUG_VECT] = 1.0 / world.dvl.rate_hz
        self.links = [LinkState(intervals=dict(self.streams)) for _ in range(links)]
        self._source: LinkState | None = None  # the link of the message being handled
        self.next_heartbeat = 0.0
        self.counts: Counter[str] = Counter()
        self.gcs_last_seen: float | None = None  # [s] last HEARTBEAT from MAV_GCS_SYSID
        self.failsafe_gcs = False
        self.last_gcs_warn = 0.0  # [s] (boot: ArduSub's first warning comes 30 s after boot at the earliest)
        self.home: tuple[float, float, float] | None = None  # NED [m] of home, once set
        self.booted = False
        self.last_update: float | None = None
        self.yaw = 0.0  # [rad] heading, held unless a velocity target gives yaw or a yaw rate

    # ----------------------------------------------------------------- receive
    @property
    def intervals(self) -> dict[int, float]:
        """The first link's stream intervals [s]."""
        return self.links[0].intervals

    def _take(self) -> Outbox:
        out = [link.outbox for link in self.links]
        for link in self.links:
            link.outbox = []
        return out

    def handle(self, msg: ml_link.Message, now: float, link: int = 0) -> Outbox:
        """Handle ``msg``, received on link number ``link``, where replies go; what to send.

        Messages to send that a failing handler leaves behind are handed out by the next call."""
        source = self.links[link]
        source.counts["received"] += 1
        self._source = source
        try:
            self._handle(msg, now)
        finally:
            self._source = None
        return self._take()

    def _handle(self, msg: ml_link.Message, now: float) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            self.counts["refused_signature" if "signature" in reason.lower() else "bad_data"] += 1
            return
        self.counts["received"] += 1
        if msg.get_srcSystem() == self.system_id and msg.get_srcComponent() == self.component_id:
            self.counts["own_ids"] += 1  # our own packets looped back: ArduPilot's routing drops them
            return
        handler = self._handlers.get(kind)
        if handler is None:
            self.counts["ignored"] += 1
            return
        handler(self, msg, now)

    def _for_me(self, msg: ml_link.Message, *, allow_broadcast: bool) -> bool:
        ts = int(getattr(msg, "target_system", 0))
        tc = int(getattr(msg, "target_component", 0))
        ok_sys = ts == self.system_id or (allow_broadcast and ts == 0)
        ok = ok_sys and tc in (0, self.component_id)
        if not ok:
            self.counts["wrong_target"] += 1
        return ok

    @property
    def gcs_sysid(self) -> int:
        return int(self.params["MAV_GCS_SYSID"])

    def _on_heartbeat(self, msg: ml_link.Message, now: float) -> None:
        # only the ground station's heartbeat (MAV_GCS_SYSID) holds off the GCS failsafe,
        # whatever component or vehicle type it claims (GCS_MAVLINK::handle_heartbeat)
        if msg.get_srcSystem() == self.gcs_sysid:
            self.gcs_last_seen = now

    def _on_pilot_input(self, msg: ml_link.Message, now: float) -> None:
        # MANUAL_CONTROL / RC_CHANNELS_OVERRIDE from the GCS also count as its heartbeat
        if msg.get_srcSystem() == self.gcs_sysid:
            self.gcs_last_seen = now
        self.counts["pilot_input_ignored"] += 1

    def _on_setpoint(self, msg: ml_link.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):  # ArduPilot's routing takes broadcasts
            return
        if self.mode != "GUIDED":  # ArduSub takes targets in GUIDED, armed or not
            self.counts["setpoint_not_guided_armed"] += 1
            return
        try:
            target = ml_veh.parse_guided_target(msg)
        except ml_link.MavlinkError:
            self.counts["setpoint_rejected"] += 1
            return
        self.setpoint = np.array(target.velocity_ned(self.yaw))
        if self.world.ndim == 2:
            self.setpoint[2] = 0.0
        self.position_target = None
        if target.position is not None:  # GCS_MAVLink_Sub.cpp: body frames rotated, offsets added
            pos = np.array(ml_sub.rotate_body_to_ned(target.position, self.yaw) if target.body
                           else target.position)
            if target.frame != mav2.MAV_FRAME_LOCAL_NED:
                pos += np.array(self.world.ned()[0])
            self.position_target = pos[: self.world.ndim]
            self.targets += 1
            self.counts["position_targets"] += 1
        if target.yaw is not None:
            self.yaw_target = _wrap(target.yaw + (self.yaw if target.yaw_relative else 0.0))
        else:
            self.yaw_target = None
        self.yaw_rate_target = target.yaw_rate
        self.setpoint_time = now
        self.counts["setpoints"] += 1

    def text(self, severity: int, text: str) -> None:
        """STATUSTEXT to every listener (ArduPilot's gcs().send_text)."""
        self.send(ml_veh.statustext(severity, text))
        self.counts["statustext"] += 1

    def _ack(self, msg: ml_link.Message, command: int, result: int) -> None:
        self.reply(ml_veh.command_ack(command, result, msg.get_srcSystem(), msg.get_srcComponent()))
        self.counts[f"ack_{ml_sub.result_name(result)[len('MAV_RESULT_'):].lower()}"] += 1

    def set_mode(self, name: str, now: float) -> bool:
        """Change to mode ``name`` as ArduSub's Sub::set_mode does; False (with its STATUSTEXT)
        when the mode needs a position estimate the vehicle does not have yet."""
        if name == self.mode:
            return True
        if name in POSITION_MODES and not self.ekf_ready:
            self.text(mav2.MAV_SEVERITY_WARNING, f"Mode change failed: {name} requires position")
            return False
        self.setpoint = np.zeros(3)  # a new mode starts from a standstill target
        self.setpoint_time = -math.inf
        self.position_target = None
        self.yaw_target = self.yaw_rate_target = None
        self.mode = name
        self.next_heartbeat = now  # ArduSub sends its HEARTBEAT at once on a mode change
        return True

    def _set_mode(self, custom_mode: int, now: float) -> int:
        name = ml_sub.MODE_NAMES.get(int(custom_mode))
        if name is None:
            self.text(mav2.MAV_SEVERITY_WARNING, f"No such mode {int(custom_mode) & 0xFF}")
            return int(mav2.MAV_RESULT_FAILED)
        return int(mav2.MAV_RESULT_ACCEPTED if self.set_mode(name, now) else mav2.MAV_RESULT_FAILED)

    def arm(self, now: float) -> None:
        self.armed = True
        self.text(mav2.MAV_SEVERITY_INFO, "Arming motors")
        if self.ekf_ready:  # ArduSub resets home to where it arms
            self._set_home(now)
        self.next_heartbeat = now

    def disarm(self, now: float) -> None:
        self.armed = False
        self.setpoint = np.zeros(3)
        self.position_target = None
        self.text(mav2.MAV_SEVERITY_INFO, "Disarming motors")
        self.next_heartbeat = now

    def _on_command(self, msg: ml_link.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):
            return
        cmd = ml_veh.parse_command(msg)
        p = cmd.params
        c = cmd.command
        if not all(math.isfinite(x) for x in p[:2]) and c != mav2.MAV_CMD_REQUEST_MESSAGE:
            self._ack(msg, c, int(mav2.MAV_RESULT_DENIED))
            return
        if c == mav2.MAV_CMD_DO_SET_MODE:
            ok = int(p[0]) & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            self._ack(msg, c, self._set_mode(int(p[1]), now) if ok else int(mav2.MAV_RESULT_DENIED))
        elif c == mav2.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                if not self.armed:
                    self.arm(now)
            elif p[0] == 0.0:
                if self.armed:
                    self.disarm(now)
            else:
                self._ack(msg, c, int(mav2.MAV_RESULT_UNSUPPORTED))
                return
            self._ack(msg, c, int(mav2.MAV_RESULT_ACCEPTED))
        elif c == mav2.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._ack(msg, c, self._set_interval(int(p[0]), p[1], now))
        elif c == mav2.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p[0]) if math.isfinite(p[0]) and 0 <= p[0] < 2**24 else -1
            if mid in self.streams or mid in _ON_REQUEST:
                self._ack(msg, c, int(mav2.MAV_RESULT_ACCEPTED))
                self._send_stream(mid, now, self._source)
            else:
                self._ack(msg, c, int(mav2.MAV_RESULT_FAILED))
        elif c == mav2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._ack(msg, c, int(mav2.MAV_RESULT_ACCEPTED))
            self._send_stream(mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION, now, self._source)
        elif c == mav2.MAV_CMD_DO_SEND_BANNER:
            self._ack(msg, c, int(mav2.MAV_RESULT_ACCEPTED))
            self.banner()
        elif c == mav2.MAV_CMD_GET_HOME_POSITION:
            self._ack(msg, c, int(mav2.MAV_RESULT_ACCEPTED))
            self._send_stream(mav2.MAVLINK_MSG_ID_HOME_POSITION, now, self._source)
            self._send_stream(mav2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, now, self._source)
        else:
            self._ack(msg, c, int(mav2.MAV_RESULT_UNSUPPORTED))

    def _set_interval(self, message_id: int, interval_us: float, now: float) -> int:
        """SET_MESSAGE_INTERVAL on the link it came from (ArduPilot: per channel)."""
        link = self._source or self.links[0]
        if message_id not in self.streams:
            return int(mav2.MAV_RESULT_DENIED)
        if interval_us == -1:
            link.intervals.pop(message_id, None)
        elif interval_us == 0:
            link.intervals[message_id] = self.streams[message_id]
        elif interval_us > 0:
            link.intervals[message_id] = max(MIN_INTERVAL, interval_us * 1e-6)
        else:
            return int(mav2.MAV_RESULT_DENIED)
        link.next_due[message_id] = now
        return int(mav2.MAV_RESULT_ACCEPTED)

    def _on_set_mode(self, msg: ml_link.Message, now: float) -> None:
        if int(msg.target_system) != self.system_id:
            self.counts["wrong_target"] += 1
            return
        ok = int(msg.base_mode) & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        result = self._set_mode(int(msg.custom_mode), now) if ok else int(mav2.MAV_RESULT_DENIED)
        self._ack(msg, mav2.MAVLINK_MSG_ID_SET_MODE, result)

    def _on_request_data_stream(self, msg: ml_link.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):
            return
        sid = int(msg.req_stream_id)
        ids = (tuple(self.streams) if sid == mav2.MAV_DATA_STREAM_ALL
               else DATA_STREAMS.get(sid, ()))
        rate = int(msg.req_message_rate)
        link = self._source or self.links[0]  # ArduPilot: the SRx_ rates of that channel
        for mid in ids:
            if int(msg.start_stop) == 0 or rate <= 0:
                link.intervals.pop(mid, None)
            else:
                link.intervals[mid] = max(MIN_INTERVAL, 1.0 / rate)
                link.next_due[mid] = now

    # ----------------------------------------------------------------- parameters
    def _send_param(self, name: str, index: int | None = None, *, to_all: bool = False) -> None:
        """PARAM_VALUE of ``name``: with its index (a list or a read by index), or 65535 (a read
        or set by name), as ArduPilot answers; to the asking link, or (``to_all``: a new value,
        ArduPilot's AP_Param::notify) to every link."""
        msg = ml_veh.typed_param_value(name, self.params[name],
                                       self.param_types.get(name, ml_sub.PARAM_REAL32),
                                       ml_sub.PARAM_INDEX_BY_NAME if index is None else index,
                                       len(self.params))
        if to_all:
            self.send(msg)
        else:
            self.reply(msg)

    def banner(self) -> None:
        """ArduPilot's send_banner: firmware and frame (on PARAM_REQUEST_LIST, DO_SEND_BANNER), on
        the asking link (GCS_MAVLINK::send_text of that channel)."""
        for text in (BANNER, "Frame: VECTORED"):
            self.reply(ml_veh.statustext(mav2.MAV_SEVERITY_INFO, text))
            self.counts["statustext"] += 1

    def _on_param_request_list(self, msg: ml_link.Message, now: float) -> None:
        if self._for_me(msg, allow_broadcast=True):
            self.banner()
            for i, name in enumerate(self.params):
                self._send_param(name, i)

    def _on_param_request_read(self, msg: ml_link.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):
            return
        names = list(self.params)
        idx = int(msg.param_index)
        if idx != -1:  # by index (ArduPilot ignores the name then)
            if 0 <= idx < len(names):
                self._send_param(names[idx], idx)
            else:
                self.counts["unknown_param"] += 1
            return
        name = ml_sub.param_id(msg.param_id)
        if name in self.params:
            self._send_param(name)
        else:
            self.counts["unknown_param"] += 1  # ArduPilot does not answer

    def _on_param_set(self, msg: ml_link.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):
            return
        name = ml_sub.param_id(msg.param_id)
        if name not in self.params:
            self.counts["unknown_param"] += 1  # ArduPilot does not answer
            return
        value = float(msg.param_value)
        if not math.isfinite(value):
            self.counts["param_refused"] += 1  # ArduPilot ignores NaN and infinity silently
            return
        if name not in READ_ONLY_PARAMS:
            rng = _INT_RANGE.get(self.param_types.get(name, ml_sub.PARAM_REAL32))
            if rng is not None:
                value = float(min(max(round(value), rng[0]), rng[1]))
            self.params[name] = float(np.float32(value))
        self._send_param(name, to_all=True)  # the value now in force, to every link (ArduPilot's notify)

    # ----------------------------------------------------------------- mission (home only)
    def _on_mission_request_list(self, msg: ml_link.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):
            return
        mtype = int(getattr(msg, "mission_type", 0))
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype not in _MISSION_TYPES:
            self.reply(ml_veh.mission_ack(*src, mav2.MAV_MISSION_UNSUPPORTED, mtype))
            return
        count = (1 if self.home is not None else 0) if mtype == mav2.MAV_MISSION_TYPE_MISSION else 0
        self.reply(ml_veh.mission_count(*src, count, mtype))

    def _on_mission_request(self, msg: ml_link.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):
            return
        mtype = int(getattr(msg, "mission_type", 0))
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype != mav2.MAV_MISSION_TYPE_MISSION or int(msg.seq) != 0:
            self.reply(ml_veh.mission_ack(*src, mav2.MAV_MISSION_INVALID_SEQUENCE, mtype))
            return
        latlon, alt = self._home_global()
        if msg.get_type() == "MISSION_REQUEST_INT":
            self.reply(ml_veh.home_mission_item_int(*src, latlon, alt))
        else:
            self.reply(ml_veh.home_mission_item(*src, latlon, alt))

    def _on_mission_upload(self, msg: ml_link.Message, now: float) -> None:
        if self._for_me(msg, allow_broadcast=True):
            self.counts["mission_refused"] += 1  # no AUTO here: no missions to store
            self.reply(ml_veh.mission_ack(msg.get_srcSystem(), msg.get_srcComponent(),
                                     mav2.MAV_MISSION_UNSUPPORTED, int(getattr(msg, "mission_type", 0))))

    def _on_mission_ack(self, msg: ml_link.Message, now: float) -> None:
        self.counts["mission_ack"] += 1

    def _on_ftp(self, msg: ml_link.Message, now: float) -> None:
        if int(msg.target_system) not in (0, self.system_id):
            self.counts["wrong_target"] += 1
            return
        reply = ml_veh.ftp_reply(msg)
        if reply is not None:
            self.counts["ftp_refused"] += 1
            self.reply(reply)

    _handlers: dict[str, Callable[[ArduSub, ml_link.Message, float], None]] = {
        "HEARTBEAT": _on_heartbeat,
        "MANUAL_CONTROL": _on_pilot_input,
        "RC_CHANNELS_OVERRIDE": _on_pilot_input,
        "SET_POSITION_TARGET_LOCAL_NED": _on_setpoint,
        "COMMAND_LONG": _on_command,
        "SET_MODE": _on_set_mode,
        "REQUEST_DATA_STREAM": _on_request_data_stream,
        "PARAM_REQUEST_LIST": _on_param_request_list,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
        "MISSION_REQUEST_LIST": _on_mission_request_list,
        "MISSION_REQUEST_INT": _on_mission_request,
        "MISSION_REQUEST": _on_mission_request,
        "MISSION_COUNT": _on_mission_upload,
        "MISSION_CLEAR_ALL": _on_mission_upload,
        "MISSION_ACK": _on_mission_ack,
        "FILE_TRANSFER_PROTOCOL": _on_ftp,
    }

    # ----------------------------------------------------------------- state over time
    def update(self, now: float) -> Outbox:
        """Once per tick, before :meth:`due`: boot text, the EKF becoming ready, the GCS
        failsafe and the heading; what to send."""
        dt = 0.0 if self.last_update is None else max(0.0, now - self.last_update)
        self.last_update = now
        if not self.booted:
            self.booted = True
            self.text(mav2.MAV_SEVERITY_INFO, "ArduPilot Ready")
        if not self.ekf_ready and now >= self.ekf_delay:
            self.ekf_ready = True
            self.text(mav2.MAV_SEVERITY_INFO, "EKF3 IMU0 origin set")
            self._set_home(now)
            self.text(mav2.MAV_SEVERITY_INFO, "EKF3 IMU0 is using GPS")
        self._gcs_failsafe(now)
        self._turn(now, dt)
        return self._take()

    def _gcs_failsafe(self, now: float) -> None:
        """ArduSub's Sub::failsafe_gcs_check: acts only after a heartbeat from MAV_GCS_SYSID
        was seen and then stopped for FS_GCS_TIMEOUT."""
        action = int(self.params["FS_GCS_ENABLE"])
        if action == FS_GCS_DISABLED or self.gcs_last_seen is None:
            return
        if now - self.gcs_last_seen < max(0.0, self.params["FS_GCS_TIMEOUT"]):
            if self.failsafe_gcs:
                self.text(mav2.MAV_SEVERITY_WARNING, "GCS Failsafe Cleared")
            self.failsafe_gcs = False
            return
        if now - self.last_gcs_warn > GCS_WARN_PERIOD:
            self.last_gcs_warn = now
            self.text(mav2.MAV_SEVERITY_WARNING, f"MYGCS: {self.gcs_sysid}, heartbeat lost")
        if self.failsafe_gcs or not self.armed:
            return
        self.failsafe_gcs = True
        self.counts["failsafe_gcs"] += 1
        if action == FS_GCS_DISARM:
            self.disarm(now)
        elif action == FS_GCS_HOLD:
            if not self.set_mode("ALT_HOLD", now):
                self.disarm(now)
        elif action == FS_GCS_SURFACE:
            if not self.set_mode("SURFACE", now):
                self.disarm(now)

    def _turn(self, now: float, dt: float) -> None:
        """The heading follows a yaw target (at ATC_SLEW_YAW) or a yaw rate while the velocity
        target is active; otherwise it is held (ArduSub's guided yaw: look at heading)."""
        if dt <= 0.0 or not self._target_active(now):
            return
        if self.yaw_rate_target is not None and self.yaw_target is None:
            self.yaw = _wrap(self.yaw + self.yaw_rate_target * dt)
        elif self.yaw_target is not None:
            slew = math.radians(max(0.0, self.params["ATC_SLEW_YAW"]) / 100.0) * dt
            err = _wrap(self.yaw_target - self.yaw)
            self.yaw = _wrap(self.yaw + max(-slew, min(slew, err)))

    def _set_home(self, now: float) -> None:
        pos, _vel = self.world.ned()
        self.home = pos
        self.params["MIS_TOTAL"] = 1.0
        self._send_stream(mav2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN, now)
        self._send_stream(mav2.MAVLINK_MSG_ID_HOME_POSITION, now)

    def _home_global(self) -> tuple[tuple[float, float], float]:
        """Home's latitude, longitude [deg] and altitude [m]; zeros before home is set (as
        ArduSub's mission item 0 then)."""
        if self.home is None:
            return (0.0, 0.0), 0.0
        return ml_veh.ned_to_latlon(self.origin, self.home[0], self.home[1]), self.origin_alt - self.home[2]

    # ----------------------------------------------------------------- control
    def _target_active(self, now: float) -> bool:
        return (self.mode == "GUIDED" and self.armed
                and now - self.setpoint_time <= ml_sub.GUIDED_VEL_TIMEOUT)

    def engaged(self) -> bool:
        """The autopilot flies the velocity target (GUIDED and armed); otherwise, on an
        over-ground vehicle, the thrusters are neutral."""
        return self.mode == "GUIDED" and self.armed

    def command(self, now: float) -> np.ndarray:
        """The velocity [m/s] the vehicle is commanded now (through the water or over ground, as
        ``world.semantics`` says), in the map's dimension: the setpoint in GUIDED and armed within
        the 3 s timeout, else zero."""
        out = self.setpoint.copy() if self._target_active(now) else np.zeros(3)
        return out[: self.world.ndim]

    def posvel_command(self, now: float) -> PosVelTarget | None:
        """The position + velocity target the autopilot flies now (map's dimension), or None for a
        velocity target: in GUIDED and armed; past the 3 s guided timeout its velocity is zeroed
        and the vehicle holds where the target has got to (``guided_posvel_control_run``)."""
        if self.position_target is None or not self.engaged():
            return None
        n = self.world.ndim
        return PosVelTarget(self.targets, tuple(float(x) for x in self.position_target),
                            tuple(float(x) for x in self.setpoint[:n]), self._target_active(now))

    # ----------------------------------------------------------------- what to send
    def _send_on(self, link: LinkState, msg: ml_link.Message) -> None:
        link.outbox.append(msg)

    def send(self, msg: ml_link.Message) -> None:
        """Queue ``msg`` for every link (ArduPilot's gcs().send_*)."""
        for link in self.links:
            self._send_on(link, msg)

    def reply(self, msg: ml_link.Message) -> None:
        """Queue ``msg`` for the link of the message being handled (every link outside a handler)."""
        if self._source is None:
            self.send(msg)
        else:
            self._send_on(self._source, msg)

    def due(self, now: float) -> Outbox:
        """HEARTBEAT every second on every link and each link's streams at its intervals; ``now``
        sim time [s]. Also what :meth:`arm`, :meth:`disarm`, :meth:`set_mode` or :meth:`text`,
        called from outside, left to send."""
        if now >= self.next_heartbeat:
            self.send(ml_veh.vehicle_heartbeat(self.mode, self.armed))
            self.next_heartbeat = now + HEARTBEAT_PERIOD
        for link in self.links:
            for mid, interval in list(link.intervals.items()):
                due = link.next_due.get(mid, now)
                if now >= due:
                    self._send_stream(mid, now, link)
                    nxt = due + interval
                    link.next_due[mid] = nxt if nxt > now else now + interval
        return self._take()

    def sys_status(self) -> ml_link.Message:
        enabled = SENSORS_ENABLED_ALWAYS
        if self.mode in _Z_MODES:
            enabled |= mav2.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        if self.mode in _XY_MODES:
            enabled |= mav2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        health = SENSORS_PRESENT if self.ekf_ready else SENSORS_PRESENT & ~_NEED_EKF
        return ml_veh.vehicle_sys_status(SENSORS_PRESENT, enabled, health)

    def _send_stream(self, mid: int, now: float, link: LinkState | None = None) -> None:
        """Message ``mid`` as it is now, to ``link`` (None: every link); nothing when there is
        nothing to send (home not set, no DVL lock)."""
        msg = self._stream_message(mid, now)
        if msg is None:
            return
        if link is None:
            self.send(msg)
        else:
            self._send_on(link, msg)

    def _stream_message(self, mid: int, now: float) -> ml_link.Message | None:
        w = self.world
        t_ms = int(now * 1000)
        pos, vel = w.ned()
        heading = math.degrees(self.yaw) % 360.0
        if mid == mav2.MAVLINK_MSG_ID_HEARTBEAT:
            return ml_veh.vehicle_heartbeat(self.mode, self.armed)
        if mid == mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return ml_veh.autopilot_version(CAPABILITIES, custom_version=b"uuvsim\0\0",
                                        uid2=f"uuv-sim-{self.system_id}".encode())
        if mid == mav2.MAVLINK_MSG_ID_HOME_POSITION:
            if self.home is None:  # ArduSub sends nothing (but acknowledges) before home is set
                return None
            latlon, alt = self._home_global()
            return ml_veh.home_position(latlon, alt, self.home, int(now * 1e6))
        if mid == mav2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            if not self.ekf_ready:
                return None
            return ml_veh.gps_global_origin(*self.origin, self.origin_alt, int(now * 1e6))
        if mid == ml_sub.TELEMETRY["LOCAL_POSITION_NED"]:
            return ml_veh.local_position_ned(t_ms, pos, vel)
        if mid == ml_sub.TELEMETRY["ATTITUDE"]:
            return ml_veh.attitude(t_ms, 0.0, 0.0, self.yaw)
        if mid == ml_sub.TELEMETRY["SCALED_PRESSURE2"]:
            return ml_veh.scaled_pressure2(t_ms, pos[2], 1000.0 * self.params["BARO_SPEC_GRAV"])
        if mid == ml_sub.TELEMETRY["SYS_STATUS"]:
            return self.sys_status()
        if mid == ml_sub.TELEMETRY["VFR_HUD"]:
            cmd = float(np.linalg.norm(self.command(now)))
            return ml_veh.vfr_hud(float(np.linalg.norm(w.state.water_velocity)), math.hypot(vel[0], vel[1]),
                              heading, 100.0 * cmd / w.max_speed, -pos[2], -vel[2])
        if mid == ml_sub.TELEMETRY["GLOBAL_POSITION_INT"]:
            return ml_veh.global_position_int(t_ms, self.origin, pos, vel, heading)
        if mid == ml_sub.SERVO_OUTPUT_RAW:
            return ml_veh.servo_output_raw(int(now * 1e6), w.pwm)
        if mid == mav2.MAVLINK_MSG_ID_EKF_STATUS_REPORT:
            flags = EKF_FLAGS_READY if self.ekf_ready else EKF_FLAGS_BOOT
            return ml_veh.ekf_status_report(flags, *EKF_RATIOS)
        if mid == ml_sub.DEBUG_VECT:
            track = w.dvl_water_track()
            return None if track is None else ml_veh.dvl_water_track(int(now * 1e6), track)
        return None


def _wrap(a: float) -> float:
    """An angle [rad] in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
