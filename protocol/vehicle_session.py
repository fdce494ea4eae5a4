"""The companion side of the MAVLink session with one ArduSub vehicle, without IO (docs/ICD.md, "MAVLink").

In the shape of h11's ``Connection``: :meth:`VehicleSession.handle` takes one parsed message and
returns what happened (:data:`Event`, frozen dataclasses); :meth:`VehicleSession.due` returns what
to send now (the companion's HEARTBEAT at 1 Hz, a command's first send and its retries until its
COMMAND_ACK). No socket, thread or clock here: time is the ``now`` argument (monotonic [s]); the
adapter (:class:`services.controller.vehicle.VehicleLink`) owns the socket and the locks.

The vehicle is the first system whose HEARTBEAT is ``MAV_TYPE_SUBMARINE``; messages of other
systems are counted and ignored. ``address`` (optional, opaque) is where a message came from: a
vehicle HEARTBEAT from a new address moves the vehicle there (a restart).
"""

from __future__ import annotations

import math
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from protocol.frames import body_to_ned
from protocol.mavlink import ardusub as ml_sub
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link

mav2 = ml_link.mav2

HEARTBEAT_PERIOD = 1.0  # [s] the companion's HEARTBEAT
ACK_TIMEOUT = 0.5  # [s] per attempt of a command
MAX_ATTEMPTS = 5
SLOW_TELEMETRY_HZ = 2.0  # [Hz] SYS_STATUS, VFR_HUD, GLOBAL_POSITION_INT
SERVO_HZ = 10.0  # [Hz] SERVO_OUTPUT_RAW (NavState.motor_pwm)
REASON_WAIT = 0.3  # [s] after a refusing COMMAND_ACK, for the STATUSTEXT that explains it
POSITION_FRESH = 1.0  # [s] a LOCAL_POSITION_NED this recent: the vehicle has a position estimate
DVL_MAX_AGE = 0.5  # [s] a DVL water track older than this is not forwarded (no water lock)
EKF_STATUS_HZ = 2.0  # [Hz] EKF_STATUS_REPORT (ArduSub SITL streams it at about 3 Hz unasked)
EKF_MAX_AGE = 3.0  # [s] an EKF_STATUS_REPORT older than this: the EKF's health is unknown
MAX_CHUNKED = 16  # STATUSTEXT ids whose end has not come yet
MAX_CHUNKS = 8  # chunks of one STATUSTEXT

Address = Any  # where a message came from (e.g. a UDP (host, port)); only compared here


# --------------------------------------------------------------------------- events
@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleFound:
    """The first submarine HEARTBEAT: the vehicle's ids."""

    system: int
    component: int
    address: Address = None


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleMoved:
    """A vehicle HEARTBEAT from a new address (e.g. the vehicle restarted)."""

    address: Address


@dataclass(frozen=True, slots=True, kw_only=True)
class LinkUp:
    """A vehicle HEARTBEAT after none for longer than the link timeout (or the first): a new epoch."""

    epoch: int


@dataclass(frozen=True, slots=True, kw_only=True)
class Heartbeat:
    mode: str
    armed: bool


@dataclass(frozen=True, slots=True, kw_only=True)
class ModeChanged:
    old: str
    new: str


@dataclass(frozen=True, slots=True, kw_only=True)
class ArmingChanged:
    armed: bool


@dataclass(frozen=True, slots=True, kw_only=True)
class CommandAck:
    command: int  # MAV_CMD
    result: int  # MAV_RESULT


@dataclass(frozen=True, slots=True, kw_only=True)
class StatusText:
    """A whole STATUSTEXT (its chunks joined), received at ``time`` [s]."""

    time: float
    severity: int  # MAV_SEVERITY
    text: str


@dataclass(frozen=True, slots=True, kw_only=True)
class EkfOrigin:
    """GPS_GLOBAL_ORIGIN, when it differs from the last one."""

    latitude: float  # [deg]
    longitude: float  # [deg]
    altitude: float  # [m] AMSL


@dataclass(frozen=True, slots=True, kw_only=True)
class Position:
    position: tuple[float, float, float]  # NED [m]
    velocity: tuple[float, float, float]  # NED over ground [m/s]


@dataclass(frozen=True, slots=True, kw_only=True)
class Attitude:
    attitude: tuple[float, float, float]  # roll, pitch, yaw [rad]


@dataclass(frozen=True, slots=True, kw_only=True)
class Depth:
    depth: float  # [m], positive down (SCALED_PRESSURE2)


@dataclass(frozen=True, slots=True, kw_only=True)
class MotorOutputs:
    pwm: tuple[int, ...]  # SERVO_OUTPUT_RAW servo1.. [us], trailing unused outputs dropped


@dataclass(frozen=True, slots=True, kw_only=True)
class WaterTrack:
    velocity: tuple[float, float, float]  # the DVL's water track in NED [m/s]


@dataclass(frozen=True, slots=True, kw_only=True)
class ParamValue:
    name: str
    value: float


@dataclass(frozen=True, slots=True, kw_only=True)
class SimState:
    """SIM_STATE of ArduPilot's SITL: the simulated vehicle's true state (altitude and velocity finite)."""

    latitude_e7: int  # [1e-7 deg]
    longitude_e7: int  # [1e-7 deg]
    altitude: float  # [m] AMSL
    velocity: tuple[float, float, float]  # NED over ground [m/s]
    yaw: float  # [rad]


@dataclass(frozen=True, slots=True, kw_only=True)
class EkfStatus:
    """EKF_STATUS_REPORT. ArduPilot's EKF3 (``NavEKF3_core::send_status_report``, ``getVariances``)
    sends in the ``*_variance`` fields the square roots of its innovation test ratios, not
    variances: 0 is a measurement that agrees with the filter, 1 the gate past which it is
    rejected; ``flags`` is MAV's EKF_STATUS_FLAGS (docs/faults.md, "Navigation quality")."""

    flags: int
    velocity_variance: float
    pos_horiz_variance: float
    pos_vert_variance: float
    compass_variance: float
    terrain_alt_variance: float


Event = (VehicleFound | VehicleMoved | LinkUp | Heartbeat | ModeChanged | ArmingChanged | CommandAck
         | StatusText | EkfOrigin | Position | Attitude | Depth | MotorOutputs | WaterTrack | ParamValue
         | SimState | EkfStatus)


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Latest telemetry of the vehicle."""

    stamp: float  # [s] UNIX time of the last update (the adapter's)
    position: tuple[float, float, float]  # NED [m]
    velocity: tuple[float, float, float]  # NED over ground [m/s]
    attitude: tuple[float, float, float]  # roll, pitch, yaw [rad]
    depth: float  # [m], positive down
    armed: bool
    mode: str
    heartbeat_age: float  # [s] since the last vehicle HEARTBEAT (inf before the first)
    have_position: bool
    motor_pwm: tuple[int, ...] | None = None  # SERVO_OUTPUT_RAW [us]
    dvl_water_velocity: tuple[float, float, float] | None = None  # NED [m/s], at most 0.5 s old
    ekf: EkfStatus | None = None  # the last EKF_STATUS_REPORT, at most EKF_MAX_AGE old
    position_age: float = math.inf  # [s] since the last LOCAL_POSITION_NED (inf before the first)


# --------------------------------------------------------------------------- readers
def dvl_water_ned(msg: Any, attitude: tuple[float, float, float]) -> tuple[float, float, float] | None:
    """The NED water velocity [m/s] of a DEBUG_VECT named ``DVL_WATER`` at ``attitude`` (roll,
    pitch, yaw [rad]), read by :func:`protocol.mavlink.companion.parse_dvl_water_track` and rotated by
    :func:`protocol.frames.body_to_ned`; None for another DEBUG_VECT or non-finite values."""
    try:
        v = ml_comp.parse_dvl_water_track(msg)
    except (ml_link.MavlinkError, AttributeError, TypeError, ValueError):  # not finite, or not a message
        return None
    if v is None or not all(math.isfinite(c) for c in attitude):
        return None
    return body_to_ned(v, *attitude)


def fresh(value: Any, received: float, now: float, max_age: float = DVL_MAX_AGE) -> Any:
    """``value`` if it was received at most ``max_age`` [s] before ``now``, else None."""
    return value if value is not None and now - received <= max_age else None


def telemetry_plan(telemetry_hz: float) -> dict[str, float]:
    """The messages the controller asks for and their intervals [s] (MAV_CMD_SET_MESSAGE_INTERVAL)."""
    fast = 1.0 / telemetry_hz
    slow = max(fast, 1.0 / SLOW_TELEMETRY_HZ)
    return {"LOCAL_POSITION_NED": fast, "ATTITUDE": fast, "SCALED_PRESSURE2": fast,
            "SYS_STATUS": slow, "VFR_HUD": slow, "GLOBAL_POSITION_INT": slow,
            "SERVO_OUTPUT_RAW": 1.0 / SERVO_HZ, "EKF_STATUS_REPORT": 1.0 / EKF_STATUS_HZ}


#: Telemetry a vehicle may refuse (the project's simulator does not stream SERVO_OUTPUT_RAW; without
#: EKF_STATUS_REPORT the controller's navigation quality is "unknown" and costs no speed).
OPTIONAL_TELEMETRY = frozenset({"SERVO_OUTPUT_RAW", "EKF_STATUS_REPORT"})


def parse_ekf_status(msg: Any) -> EkfStatus | None:
    """The :class:`EkfStatus` of an EKF_STATUS_REPORT; None when a ratio is not finite or negative."""
    try:
        vals = tuple(float(getattr(msg, n)) for n in _EKF_FIELDS)
        flags = int(msg.flags)
    except (AttributeError, TypeError, ValueError, OverflowError):
        return None
    if not all(math.isfinite(v) and v >= 0.0 for v in vals) or not 0 <= flags <= 0xFFFF:
        return None
    return EkfStatus(flags=flags, **dict(zip(_EKF_FIELDS, vals, strict=True)))


_EKF_FIELDS = ("velocity_variance", "pos_horiz_variance", "pos_vert_variance", "compass_variance",
               "terrain_alt_variance")


# --------------------------------------------------------------------------- commands
@dataclass(slots=True)
class _Command:
    """A COMMAND_LONG in flight: ``build(confirmation)`` is sent until its COMMAND_ACK."""

    build: Callable[[int], Any]
    deadline: float  # [s]
    attempts: int = 0
    sent: float = -math.inf  # [s] the last attempt
    again: bool = False  # MAV_RESULT_IN_PROGRESS: send the next attempt now
    done: bool = False
    result: int | None = None  # MAV_RESULT; None: no answer


@dataclass
class VehicleSession:
    """What the companion computer knows of the vehicle and what it must send; see the module doc."""

    source_system: int = ml_link.COMPANION_SYSTEM
    source_component: int = ml_link.COMPANION_COMPONENT
    link_timeout: float = 3.0  # [s] without a vehicle HEARTBEAT: the link is down
    water_density: float = ml_sub.FRESH_WATER  # [kg/m^3]
    counts: Counter[str] = field(default_factory=Counter)
    target_system: int | None = None
    target_component: int = ml_link.VEHICLE_COMPONENT
    vehicle_address: Address = None
    epoch: int = 0  # +1 each time the vehicle (re)appears: first HEARTBEAT, after a loss, new address
    hb_time: float = -math.inf  # [s] last vehicle HEARTBEAT
    hb_count: int = 0
    mode: str = "UNKNOWN"
    armed: bool = False
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    have_position: bool = False
    have_attitude: bool = False  # an ATTITUDE arrived (body_frd setpoints need its yaw)
    pos_time: float = -math.inf  # [s] last LOCAL_POSITION_NED
    depth: float | None = None
    pwm: tuple[int, ...] | None = None
    dvl: tuple[float, float, float] | None = None
    dvl_time: float = -math.inf  # [s] last DVL water track
    ekf: EkfStatus | None = None
    ekf_time: float = -math.inf  # [s] last EKF_STATUS_REPORT
    origin: tuple[float, float, float] | None = None  # EKF origin [deg, deg, m]
    params: dict[str, float] = field(default_factory=dict)
    acks: dict[int, tuple[int, float]] = field(default_factory=dict)  # command -> (result, time [s])
    guided_accepted: bool | None = None  # the last DO_SET_MODE GUIDED answer (set by the caller)
    updates: int = 0  # messages of the vehicle taken into the state
    texts: deque[tuple[float, int, str]] = field(default_factory=lambda: deque(maxlen=64))
    new_texts: deque[tuple[float, int, str]] = field(default_factory=lambda: deque(maxlen=256))
    _chunks: dict[int, list[str]] = field(default_factory=dict)  # STATUSTEXT id -> chunks so far
    _commands: dict[int, _Command] = field(default_factory=dict)
    _next_heartbeat: float = 0.0  # [s]

    # ----------------------------------------------------------------- receive
    def handle(self, msg: Any, now: float, address: Address = None) -> list[Event]:
        """The events of one parsed message (``BAD_DATA`` included) received at ``now`` [s]."""
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", "")).lower()
            self.counts["refused_signature" if "signature" in reason else "bad_data"] += 1
            return []
        src = msg.get_srcSystem()
        out: list[Event] = []
        if self.target_system is None:
            if kind == "HEARTBEAT" and int(msg.type) == mav2.MAV_TYPE_SUBMARINE:
                self.target_system, self.target_component = src, msg.get_srcComponent()
                out.append(VehicleFound(system=src, component=self.target_component, address=address))
            else:
                self.counts["before_vehicle"] += 1
                return []
        if src != self.target_system:
            self.counts["foreign_system"] += 1
            return out
        self.counts["received"] += 1
        handler = _HANDLERS.get(kind)
        if handler is None:
            return out
        taken = handler(self, msg, now, address, out)
        if taken is not False:
            self.updates += 1
        return out

    def _on_heartbeat(self, msg: Any, now: float, address: Address, out: list[Event]) -> bool:
        if msg.get_srcComponent() != self.target_component or int(msg.type) != mav2.MAV_TYPE_SUBMARINE:
            return False
        if address is not None and address != self.vehicle_address:
            if self.vehicle_address is not None:  # e.g. the vehicle restarted
                self.counts["address_changes"] += 1
                self.epoch += 1
                out.append(VehicleMoved(address=address))
            self.vehicle_address = address
        if now - self.hb_time > self.link_timeout:  # the first, or back after a loss
            self.epoch += 1
            out.append(LinkUp(epoch=self.epoch))
        hb = ml_comp.parse_heartbeat(msg)
        if hb.mode != self.mode:
            out.append(ModeChanged(old=self.mode, new=hb.mode))
        if hb.armed != self.armed:
            out.append(ArmingChanged(armed=hb.armed))
        self.armed, self.mode = hb.armed, hb.mode
        self.hb_time = now
        self.hb_count += 1
        out.append(Heartbeat(mode=hb.mode, armed=hb.armed))
        return True

    def _on_local_position(self, msg: Any, now: float, address: Address, out: list[Event]) -> bool:
        vals = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        if not all(math.isfinite(v) for v in vals):
            self.counts["non_finite"] += 1
            return False
        self.position = (float(msg.x), float(msg.y), float(msg.z))
        self.velocity = (float(msg.vx), float(msg.vy), float(msg.vz))
        self.have_position = True
        self.pos_time = now
        out.append(Position(position=self.position, velocity=self.velocity))
        return True

    def _on_attitude(self, msg: Any, now: float, address: Address, out: list[Event]) -> bool:
        att = (float(msg.roll), float(msg.pitch), float(msg.yaw))
        if all(math.isfinite(v) for v in att):
            self.attitude = att
            self.have_attitude = True
            out.append(Attitude(attitude=att))
        return True

    def _on_servo_output(self, msg: Any, now: float, address: Address, out: list[Event]) -> bool:
        pwm = ml_comp.parse_servo_output_raw(msg)
        if pwm is not None:
            self.pwm = pwm
            out.append(MotorOutputs(pwm=pwm))
        return True

    def _on_debug_vect(self, msg: Any, now: float, address: Address, out: list[Event]) -> bool:
        w = dvl_water_ned(msg, self.attitude)
        if w is None:
            return False
        self.dvl, self.dvl_time = w, now
        out.append(WaterTrack(velocity=w))
        return True

    def _on_pressure(self, msg: Any, now: float, address: Address, out: list[Event]) -> bool:
        d = ml_sub.depth_from_pressure(float(msg.press_abs), self.water_density)
        if math.isfinite(d):
            self.depth = d
            out.append(Depth(depth=d))
        return True

    def _on_command_ack(self, msg: Any, now: float, address: Address, out: list[Event]) -> bool:
        to = (int(getattr(msg, "target_system", 0)), int(getattr(msg, "target_component", 0)))
        if to[0] not in (0, self.source_system) or to[1] not in (0, self.source_component):
            self.counts["acks_for_others"] += 1  # e.g. the ground station's command
            return False
        command, result = int(msg.command), int(msg.result)
        self.acks[command] = (result, now)
        c = self._commands.get(command)
        if c is not None and not c.done and c.attempts > 0:
            if result == mav2.MAV_RESULT_IN_PROGRESS:
                c.again = True
            else:
                c.done, c.result = True, result
        out.append(CommandAck(command=command, result=result))
        return True

    def _on_statustext(self, msg: Any, now: float, address: Address, out: list[Event]) -> bool:
        st = ml_comp.parse_statustext(msg)
        if st.chunk_id == 0:
            text = st.text
        else:
            parts = self._chunks.setdefault(st.chunk_id, [])
            parts.append(st.text)
            if not st.last_chunk and len(parts) < MAX_CHUNKS:
                return True
            text = "".join(self._chunks.pop(st.chunk_id))
        if len(self._chunks) > MAX_CHUNKED:  # chunks whose end never came
            self._chunks.clear()
        text = text.strip()
        if not text:
            return True
        entry = (now, st.severity, text)
        self.texts.append(entry)
        self.new_texts.append(entry)
        self.counts["statustext"] += 1
        out.append(StatusText(time=now, severity=st.severity, text=text))
        return True

    def _on_origin(self, msg: Any, now: float, address: Address, out: list[Event]) -> bool:
        origin = ml_comp.parse_gps_global_origin(msg)
        if all(math.isfinite(v) for v in origin) and abs(origin[0]) <= 90 and abs(origin[1]) <= 180:
            if origin != self.origin:
                out.append(EkfOrigin(latitude=origin[0], longitude=origin[1], altitude=origin[2]))
            self.origin = origin
        return True

    def _on_param_value(self, msg: Any, now: float, address: Address, out: list[Event]) -> bool:
        value = float(msg.param_value)
        if math.isfinite(value):
            name = ml_sub.param_id(msg.param_id)
            self.params[name] = value
            out.append(ParamValue(name=name, value=value))
        return True

    def _on_sim_state(self, msg: Any, now: float, address: Address, out: list[Event]) -> bool:
        alt, vel = float(msg.alt), (float(msg.vn), float(msg.ve), float(msg.vd))
        if not all(math.isfinite(v) for v in (alt, *vel)):
            self.counts["non_finite"] += 1
            return False
        out.append(SimState(latitude_e7=int(msg.lat_int), longitude_e7=int(msg.lon_int), altitude=alt,
                            velocity=vel, yaw=float(msg.yaw)))
        return True

    def _on_ekf_status(self, msg: Any, now: float, address: Address, out: list[Event]) -> bool:
        ekf = parse_ekf_status(msg)
        if ekf is None:
            self.counts["non_finite"] += 1
            return False
        self.ekf, self.ekf_time = ekf, now
        out.append(ekf)
        return True

    # ----------------------------------------------------------------- send
    def begin_command(self, command: int, build: Callable[[int], Any], deadline: float) -> None:
        """Send the COMMAND_LONG ``build(confirmation)`` (from the next :meth:`due`) until a
        COMMAND_ACK of ``command`` answers it: at most :data:`MAX_ATTEMPTS` times,
        :data:`ACK_TIMEOUT` apart, before ``deadline`` [s]; see :meth:`command_result`."""
        self._commands[command] = _Command(build, deadline)

    def command_done(self, command: int) -> bool:
        c = self._commands.get(command)
        return c is None or c.done

    def command_result(self, command: int) -> int | None:
        """The MAV_RESULT of the finished ``command`` (None: no answer), forgotten then."""
        c = self._commands.pop(command, None)
        return None if c is None else c.result

    def cancel_command(self, command: int) -> None:
        self._commands.pop(command, None)

    def due(self, now: float) -> list[Any]:
        """The messages to send at ``now`` [s]: the companion's HEARTBEAT (once the vehicle is
        known) and the commands' attempts."""
        out: list[Any] = []
        if self.target_system is not None and now >= self._next_heartbeat:
            out.append(ml_comp.companion_heartbeat())
            self._next_heartbeat = now + HEARTBEAT_PERIOD
        for c in self._commands.values():
            if c.done:
                continue
            if c.attempts > 0 and not c.again:
                if now < min(c.deadline, c.sent + ACK_TIMEOUT):
                    continue
                self.counts["ack_timeouts"] += 1
            if c.attempts >= MAX_ATTEMPTS or now >= c.deadline or self.target_system is None:
                c.done, c.result = True, None
                continue
            out.append(c.build(c.attempts))
            c.attempts, c.sent, c.again = c.attempts + 1, now, False
        return out

    def next_due(self) -> float:
        """[s] when :meth:`due` has something to send next (inf: nothing planned)."""
        t = self._next_heartbeat if self.target_system is not None else math.inf
        for c in self._commands.values():
            if not c.done:
                t = min(t, c.deadline, -math.inf if c.again or c.attempts == 0 else c.sent + ACK_TIMEOUT)
        return t

    # ----------------------------------------------------------------- queries
    def link_ok(self, now: float) -> bool:
        return now - self.hb_time <= self.link_timeout

    def take_texts(self) -> list[tuple[float, int, str]]:
        """The STATUSTEXTs since the last call: (time [s], MAV_SEVERITY, text)."""
        out = list(self.new_texts)
        self.new_texts.clear()
        return out

    def reason_until(self, command: int, now: float) -> float:
        """[s] until which a STATUSTEXT may still explain the refusal of ``command``."""
        return self.acks.get(command, (0, now))[1] + REASON_WAIT

    def reason(self, since: float, until: float) -> str | None:
        """The autopilot's reason for a command refused between ``since`` and ``until`` [s]: the
        most severe text of that window (ArduSub sends it just before the ACK), then the latest."""
        found = [t for t in self.texts if since - 0.05 <= t[0] <= until]
        return min(found, key=lambda t: (t[1], -t[0]))[2] if found else None

    def preflight(self, now: float) -> dict[str, Any]:
        """What stands between the vehicle and GUIDED flight, for the Status."""
        origin = self.origin
        gcs_sysid = self.params.get("MAV_GCS_SYSID", self.params.get("SYSID_MYGCS"))
        return {
            "heartbeat": now - self.hb_time <= self.link_timeout,
            "position_valid": now - self.pos_time <= POSITION_FRESH,
            "ekf_origin": None if origin is None else
            {"latitude": origin[0], "longitude": origin[1], "altitude": origin[2]},
            "guided_accepted": self.guided_accepted,
            "armed": self.armed,
            "fs_gcs_enable": self.params.get("FS_GCS_ENABLE"),
            "fs_pilot_input": self.params.get("FS_PILOT_INPUT"),
            "gcs_sysid": gcs_sysid,
            "source": [self.source_system, self.source_component],
        }

    def state(self, now: float, stamp: float) -> VehicleState:
        """A snapshot of the latest telemetry at ``now`` [s]; ``stamp`` the UNIX time of the last update."""
        return VehicleState(stamp=stamp, position=self.position, velocity=self.velocity,
                            attitude=self.attitude,
                            depth=self.depth if self.depth is not None else self.position[2],
                            armed=self.armed, mode=self.mode, heartbeat_age=now - self.hb_time,
                            have_position=self.have_position, motor_pwm=self.pwm,
                            dvl_water_velocity=fresh(self.dvl, self.dvl_time, now),
                            ekf=fresh(self.ekf, self.ekf_time, now, EKF_MAX_AGE),
                            position_age=now - self.pos_time)


_Handler = Callable[[VehicleSession, Any, float, Address, list[Event]], bool]

#: Message type -> handler (True: taken into the state).
_HANDLERS: dict[str, _Handler] = {
    "HEARTBEAT": VehicleSession._on_heartbeat,
    "LOCAL_POSITION_NED": VehicleSession._on_local_position,
    "ATTITUDE": VehicleSession._on_attitude,
    "SERVO_OUTPUT_RAW": VehicleSession._on_servo_output,
    "DEBUG_VECT": VehicleSession._on_debug_vect,
    "SCALED_PRESSURE2": VehicleSession._on_pressure,
    "COMMAND_ACK": VehicleSession._on_command_ack,
    "STATUSTEXT": VehicleSession._on_statustext,
    "GPS_GLOBAL_ORIGIN": VehicleSession._on_origin,
    "PARAM_VALUE": VehicleSession._on_param_value,
    "SIM_STATE": VehicleSession._on_sim_state,
    "EKF_STATUS_REPORT": VehicleSession._on_ekf_status,
}
