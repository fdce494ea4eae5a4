"""The simulated vehicle as a ground station sees it: an ArduSub autopilot over MAVLink 2.

:class:`World` is the physical side (kinematics, current, map; pure), :class:`ArduSub` the
autopilot side (modes, arming, setpoints, telemetry streams, parameters; MAVLink IO through
:mod:`protocol.mavlink`), and :class:`SimLoop` runs both at a fixed rate with sim time equal to
wall time.

ArduSub behaviour reproduced here:

* HEARTBEAT at 1 Hz as MAV_TYPE_SUBMARINE / MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode as ArduSub
  computes it, custom_mode from ArduSub's mode table; boots in MANUAL, disarmed.
* COMMAND_LONG: MAV_CMD_DO_SET_MODE, MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_SET_MESSAGE_INTERVAL,
  MAV_CMD_REQUEST_MESSAGE answered with COMMAND_ACK; any other command gets
  MAV_RESULT_UNSUPPORTED. The SET_MODE message is acknowledged like ArduPilot does (COMMAND_ACK
  with command = 11, the SET_MODE message id). REQUEST_DATA_STREAM sets stream rates (no ack,
  as in ArduPilot). PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET answer PARAM_VALUE.
* SET_POSITION_TARGET_LOCAL_NED is obeyed only in GUIDED and armed, only in MAV_FRAME_LOCAL_NED
  with a velocity-only type mask and finite values, and only when addressed to this system;
  everything else is counted and ignored. After :data:`protocol.mavlink.GUIDED_VEL_TIMEOUT`
  (3 s) without a setpoint the commanded velocity is zero.
* The setpoint is a velocity **through the water** [m/s] (the simulated vehicle has no
  over-ground velocity loop: rejecting the current is the controller's job, paper eqs. 4-5).
* With a signing key, unsigned or wrongly signed packets (setpoints and commands alike) are
  refused by pymavlink's signing layer and counted; replays are refused by its timestamps.

Depth is reported as SCALED_PRESSURE2 with water of density ``1000 * BARO_SPEC_GRAV`` [kg/m^3]
(1000 fresh water by default, 1024 sea water). In a 2D scenario the vehicle stays at the
constant depth ``[sim] depth`` [m] and the z component of setpoints is ignored.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from protocol import mavlink as ml
from sim.currents import CurrentField
from sim.physics import BodyState, Grid, StepResult, step

log = logging.getLogger(__name__)

mav2 = ml.mav2

#: Default stream intervals [s] before anyone asks (ArduSub streams at its SRx_ rates).
DEFAULT_INTERVALS: dict[int, float] = {
    ml.TELEMETRY["LOCAL_POSITION_NED"]: 0.1,
    ml.TELEMETRY["ATTITUDE"]: 0.1,
    ml.TELEMETRY["SCALED_PRESSURE2"]: 0.2,
    ml.TELEMETRY["SYS_STATUS"]: 1.0,
    ml.TELEMETRY["VFR_HUD"]: 0.25,
    ml.TELEMETRY["GLOBAL_POSITION_INT"]: 0.2,
}
#: REQUEST_DATA_STREAM stream id -> messages (ArduPilot's grouping).
DATA_STREAMS: dict[int, tuple[int, ...]] = {
    mav2.MAV_DATA_STREAM_RAW_SENSORS: (ml.TELEMETRY["SCALED_PRESSURE2"],),
    mav2.MAV_DATA_STREAM_EXTENDED_STATUS: (ml.TELEMETRY["SYS_STATUS"],),
    mav2.MAV_DATA_STREAM_POSITION: (ml.TELEMETRY["LOCAL_POSITION_NED"], ml.TELEMETRY["GLOBAL_POSITION_INT"]),
    mav2.MAV_DATA_STREAM_EXTRA1: (ml.TELEMETRY["ATTITUDE"],),
    mav2.MAV_DATA_STREAM_EXTRA2: (ml.TELEMETRY["VFR_HUD"],),
}
MIN_INTERVAL = 0.01  # [s] fastest stream (the loop runs at 50 Hz, so 20 ms in practice)
HEARTBEAT_PERIOD = 1.0  # [s]
MAX_MESSAGES_PER_POLL = 500
MAX_SUBSTEP = 0.02  # [s] physics substep
MAX_CATCH_UP = 2.0  # [s] a longer stall is skipped (counted), not integrated


# --------------------------------------------------------------------------- physics side
@dataclass(slots=True)
class World:
    """The vehicle in its water: kinematics (sim.physics), the current and the map.

    Positions [m] in the map frame of the scenario's dimension; ``depth`` [m] is the constant
    depth of a 2D scenario.
    """

    grid: Grid
    current: CurrentField
    state: BodyState
    tau: float = 0.5  # [s]
    max_speed: float = 2.0  # [m/s] through the water
    depth: float = 2.0  # [m] 2D only
    ground_velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    collisions: int = 0
    in_contact: bool = False

    @property
    def ndim(self) -> int:
        return int(self.state.position.shape[0])

    def current_now(self) -> np.ndarray:
        return self.current.current_at(self.state.position, self.state.t)

    def advance(self, dt: float, v_cmd_water: np.ndarray) -> bool:
        """Integrate ``dt`` [s] in substeps of at most :data:`MAX_SUBSTEP`; True if a
        collision started during it."""
        n = max(1, math.ceil(dt / MAX_SUBSTEP - 1e-9))
        h = dt / n
        started = False
        for _ in range(n):
            r: StepResult = step(self.state, h, v_cmd_water, self.current_now(), tau=self.tau,
                                 max_speed=self.max_speed, grid=self.grid)
            self.state, self.ground_velocity = r.state, r.ground_velocity
            if r.collided and not self.in_contact:
                self.collisions += 1
                started = True
            self.in_contact = r.collided
        return started

    def ned(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Position [m] and velocity over ground [m/s] as 3D NED (2D: constant depth)."""
        p, v = self.state.position, self.ground_velocity
        if self.ndim == 2:
            return (float(p[0]), float(p[1]), self.depth), (float(v[0]), float(v[1]), 0.0)
        return (float(p[0]), float(p[1]), float(p[2])), (float(v[0]), float(v[1]), float(v[2]))


# --------------------------------------------------------------------------- autopilot side
def default_params(system_id: int, max_speed: float) -> dict[str, float]:
    """A few real ArduSub parameters with the values this simulator behaves by."""
    return {
        "SYSID_THISMAV": float(system_id),
        "SYSID_MYGCS": float(ml.GCS_SYSTEM),
        "FRAME_CONFIG": 1.0,  # vectored (BlueROV2)
        "SURFACE_DEPTH": -10.0,  # [cm]
        "BARO_SPEC_GRAV": 1.0,  # fresh water
        "FS_GCS_ENABLE": 0.0,
        "WPNAV_SPEED": round(max_speed * 100.0),  # [cm/s]
    }


class ArduSub:
    """ArduSub's MAVLink face over ``conn`` (a pymavlink connection from protocol.mavlink.connect),
    driving ``world``. Call :meth:`poll` then :meth:`command` and :meth:`send_due` each tick;
    ``now`` is sim time [s]."""

    def __init__(self, conn: object, world: World, *, system_id: int = ml.VEHICLE_SYSTEM,
                 component_id: int = ml.VEHICLE_COMPONENT, origin: tuple[float, float] = (47.0, 8.0),
                 signed: bool = False) -> None:
        self.conn = conn
        self.world = world
        self.system_id = system_id
        self.component_id = component_id
        self.origin = origin
        self.signed = signed
        self.mode = "MANUAL"
        self.armed = False
        self.setpoint = np.zeros(3)  # NED [m/s] through the water
        self.setpoint_time = -math.inf  # [s] sim time of the last accepted setpoint
        self.params = default_params(system_id, world.max_speed)
        self.intervals: dict[int, float] = dict(DEFAULT_INTERVALS)
        self.next_due: dict[int, float] = {}
        self.next_heartbeat = 0.0
        self.counts: Counter[str] = Counter()
        self.last_gcs_heartbeat = -math.inf
        self.yaw = 0.0  # [rad]

    # ----------------------------------------------------------------- receive
    def poll(self, now: float, limit: int = MAX_MESSAGES_PER_POLL) -> int:
        """Handle up to ``limit`` waiting messages; returns how many were read."""
        n = 0
        for n in range(1, limit + 1):  # noqa: B007 (n is the count read)
            try:
                msg = self.conn.recv_match(blocking=False, timeout=0.01)  # type: ignore[attr-defined]
            except (OSError, ml.MAVError) as exc:
                self.counts["receive_errors"] += 1
                log.warning("MAVLink receive failed: %s", exc)
                return n
            if msg is None:
                return n - 1
            try:
                self.handle(msg, now)
            except Exception:  # a message must never stop the vehicle: count, log, go on
                self.counts["handler_errors"] += 1
                log.exception("failed to handle %s", msg.get_type())
        return n

    def handle(self, msg: ml.Message, now: float) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            self.counts["refused_signature" if "signature" in reason.lower() else "bad_data"] += 1
            return
        self.counts["received"] += 1
        handler = self._handlers.get(kind)
        if handler is None:
            self.counts["ignored"] += 1
            return
        handler(self, msg, now)

    def _for_me(self, msg: ml.Message, *, allow_broadcast: bool) -> bool:
        ts = int(getattr(msg, "target_system", 0))
        tc = int(getattr(msg, "target_component", 0))
        ok_sys = ts == self.system_id or (allow_broadcast and ts == 0)
        ok = ok_sys and tc in (0, self.component_id)
        if not ok:
            self.counts["wrong_target"] += 1
        return ok

    def _on_heartbeat(self, msg: ml.Message, now: float) -> None:
        if msg.get_srcSystem() != self.system_id:
            self.last_gcs_heartbeat = now

    def _on_setpoint(self, msg: ml.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=False):
            return
        if not (self.mode == "GUIDED" and self.armed):
            self.counts["setpoint_not_guided_armed"] += 1
            return
        try:
            v = ml.parse_velocity_setpoint(msg)
        except ml.MavlinkError as exc:
            self.counts["setpoint_rejected"] += 1
            log.debug("setpoint rejected: %s", exc)
            return
        self.setpoint = np.array(v)
        if self.world.ndim == 2:
            self.setpoint[2] = 0.0
        self.setpoint_time = now
        self.counts["setpoints"] += 1

    def _ack(self, msg: ml.Message, command: int, result: int) -> None:
        self.send(ml.command_ack(command, result, msg.get_srcSystem(), msg.get_srcComponent()))
        self.counts[f"ack_{ml.result_name(result)[len('MAV_RESULT_'):].lower()}"] += 1

    def _set_mode(self, custom_mode: int) -> int:
        name = ml.MODE_NAMES.get(int(custom_mode))
        if name is None:
            return int(mav2.MAV_RESULT_DENIED)
        if name != self.mode:
            self.setpoint = np.zeros(3)  # a new mode starts from a standstill target
            self.setpoint_time = -math.inf
        self.mode = name
        return int(mav2.MAV_RESULT_ACCEPTED)

    def _on_command(self, msg: ml.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):
            return
        cmd = ml.parse_command(msg)
        p = cmd.params
        if not all(math.isfinite(x) for x in p[:2]) and cmd.command != mav2.MAV_CMD_REQUEST_MESSAGE:
            self._ack(msg, cmd.command, int(mav2.MAV_RESULT_DENIED))
            return
        if cmd.command == mav2.MAV_CMD_DO_SET_MODE:
            ok = int(p[0]) & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            self._ack(msg, cmd.command, self._set_mode(int(p[1])) if ok else int(mav2.MAV_RESULT_DENIED))
        elif cmd.command == mav2.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                self._ack(msg, cmd.command, int(mav2.MAV_RESULT_DENIED))
                return
            self.armed = p[0] == 1.0
            if not self.armed:
                self.setpoint = np.zeros(3)
            self._ack(msg, cmd.command, int(mav2.MAV_RESULT_ACCEPTED))
            self.next_heartbeat = now  # report the new state at once, as ArduSub does
        elif cmd.command == mav2.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._ack(msg, cmd.command, self._set_interval(int(p[0]), p[1], now))
        elif cmd.command == mav2.MAV_CMD_REQUEST_MESSAGE:
            mid = int(p[0]) if math.isfinite(p[0]) else -1
            if mid in DEFAULT_INTERVALS or mid == mav2.MAVLINK_MSG_ID_HEARTBEAT:
                self._ack(msg, cmd.command, int(mav2.MAV_RESULT_ACCEPTED))
                self._send_stream(mid, now)
            else:
                self._ack(msg, cmd.command, int(mav2.MAV_RESULT_DENIED))
        else:
            self._ack(msg, cmd.command, int(mav2.MAV_RESULT_UNSUPPORTED))

    def _set_interval(self, message_id: int, interval_us: float, now: float) -> int:
        if message_id not in DEFAULT_INTERVALS:
            return int(mav2.MAV_RESULT_DENIED)
        if interval_us == -1:
            self.intervals.pop(message_id, None)
        elif interval_us == 0:
            self.intervals[message_id] = DEFAULT_INTERVALS[message_id]
        elif interval_us > 0:
            self.intervals[message_id] = max(MIN_INTERVAL, interval_us * 1e-6)
        else:
            return int(mav2.MAV_RESULT_DENIED)
        self.next_due[message_id] = now
        return int(mav2.MAV_RESULT_ACCEPTED)

    def _on_set_mode(self, msg: ml.Message, now: float) -> None:
        if int(msg.target_system) != self.system_id:
            self.counts["wrong_target"] += 1
            return
        ok = int(msg.base_mode) & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        result = self._set_mode(int(msg.custom_mode)) if ok else int(mav2.MAV_RESULT_DENIED)
        self._ack(msg, mav2.MAVLINK_MSG_ID_SET_MODE, result)

    def _on_request_data_stream(self, msg: ml.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):
            return
        sid = int(msg.req_stream_id)
        ids = (tuple(DEFAULT_INTERVALS) if sid == mav2.MAV_DATA_STREAM_ALL
               else DATA_STREAMS.get(sid, ()))
        rate = int(msg.req_message_rate)
        for mid in ids:
            if int(msg.start_stop) == 0 or rate <= 0:
                self.intervals.pop(mid, None)
            else:
                self.intervals[mid] = max(MIN_INTERVAL, 1.0 / rate)
                self.next_due[mid] = now

    def _send_param(self, name: str) -> None:
        names = list(self.params)
        self.send(ml.param_value(name, self.params[name], names.index(name), len(names)))

    def _on_param_request_list(self, msg: ml.Message, now: float) -> None:
        if self._for_me(msg, allow_broadcast=True):
            for name in self.params:
                self._send_param(name)

    def _on_param_request_read(self, msg: ml.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):
            return
        names = list(self.params)
        idx = int(msg.param_index)
        name = names[idx] if 0 <= idx < len(names) else ml.param_id(msg.param_id)
        if name in self.params:
            self._send_param(name)
        else:
            self.counts["unknown_param"] += 1

    def _on_param_set(self, msg: ml.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=False):
            return
        name = ml.param_id(msg.param_id)
        if name in self.params and math.isfinite(msg.param_value) and name != "SYSID_THISMAV":
            self.params[name] = float(msg.param_value)
        if name in self.params:
            self._send_param(name)  # ArduPilot answers with the value now in force
        else:
            self.counts["unknown_param"] += 1

    _handlers: dict[str, Callable[[ArduSub, ml.Message, float], None]] = {
        "HEARTBEAT": _on_heartbeat,
        "SET_POSITION_TARGET_LOCAL_NED": _on_setpoint,
        "COMMAND_LONG": _on_command,
        "SET_MODE": _on_set_mode,
        "REQUEST_DATA_STREAM": _on_request_data_stream,
        "PARAM_REQUEST_LIST": _on_param_request_list,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "PARAM_SET": _on_param_set,
    }

    # ----------------------------------------------------------------- control
    def command(self, now: float) -> np.ndarray:
        """The velocity through the water [m/s] the vehicle is commanded now, in the map's
        dimension: the setpoint in GUIDED and armed within the 3 s timeout, else zero."""
        v = self.setpoint
        active = (self.mode == "GUIDED" and self.armed
                  and now - self.setpoint_time <= ml.GUIDED_VEL_TIMEOUT)
        out = v.copy() if active else np.zeros(3)
        return out[: self.world.ndim]

    # ----------------------------------------------------------------- send
    def send(self, msg: ml.Message) -> None:
        try:
            self.conn.mav.send(msg)  # type: ignore[attr-defined]
            self.counts["sent"] += 1
        except OSError as exc:  # nobody listening yet, network down: telemetry is best effort
            self.counts["send_errors"] += 1
            log.debug("MAVLink send failed: %s", exc)

    def send_due(self, now: float) -> None:
        """HEARTBEAT every second and each stream at its interval; ``now`` sim time [s]."""
        if now >= self.next_heartbeat:
            self.send(ml.vehicle_heartbeat(self.mode, self.armed))
            self.next_heartbeat = now + HEARTBEAT_PERIOD
        for mid, interval in list(self.intervals.items()):
            due = self.next_due.get(mid, now)
            if now >= due:
                self._send_stream(mid, now)
                nxt = due + interval
                self.next_due[mid] = nxt if nxt > now else now + interval

    def _send_stream(self, mid: int, now: float) -> None:
        w = self.world
        t_ms = int(now * 1000)
        pos, vel = w.ned()
        wv = w.state.water_velocity
        if float(np.linalg.norm(wv[:2])) > 0.05:
            self.yaw = math.atan2(float(wv[1]), float(wv[0]))
        heading = math.degrees(self.yaw) % 360.0
        if mid == mav2.MAVLINK_MSG_ID_HEARTBEAT:
            self.send(ml.vehicle_heartbeat(self.mode, self.armed))
        elif mid == ml.TELEMETRY["LOCAL_POSITION_NED"]:
            self.send(ml.local_position_ned(t_ms, pos, vel))
        elif mid == ml.TELEMETRY["ATTITUDE"]:
            self.send(ml.attitude(t_ms, 0.0, 0.0, self.yaw))
        elif mid == ml.TELEMETRY["SCALED_PRESSURE2"]:
            density = 1000.0 * self.params["BARO_SPEC_GRAV"]
            self.send(ml.scaled_pressure2(t_ms, pos[2], density))
        elif mid == ml.TELEMETRY["SYS_STATUS"]:
            self.send(ml.sys_status())
        elif mid == ml.TELEMETRY["VFR_HUD"]:
            cmd = float(np.linalg.norm(self.command(now)))
            self.send(ml.vfr_hud(float(np.linalg.norm(wv)), math.hypot(vel[0], vel[1]), heading,
                                 100.0 * cmd / w.max_speed, -pos[2], -vel[2]))
        elif mid == ml.TELEMETRY["GLOBAL_POSITION_INT"]:
            self.send(ml.global_position_int(t_ms, self.origin, pos, vel, heading))

    def stats(self) -> dict[str, int]:
        out = dict(self.counts)
        if self.signed:
            out.update({f"signing_{k}": v for k, v in ml.signing_stats(self.conn).items()})
        return out


# --------------------------------------------------------------------------- loop
@dataclass(frozen=True, slots=True)
class Tick:
    """What one loop iteration did: sim time [s], whether a collision started."""

    sim_time: float
    collision_started: bool


class SimLoop:
    """Runs :class:`ArduSub` and its :class:`World` at ``rate_hz`` with sim time == wall time.

    Ticks are scheduled on absolute deadlines ``t0 + k / rate_hz`` of ``time.monotonic`` (no
    drift); each tick integrates exactly the wall time elapsed since the previous one (in
    substeps), so a late tick does not slow the simulated clock. A stall longer than
    :data:`MAX_CATCH_UP` is skipped and counted.
    """

    def __init__(self, vehicle: ArduSub, *, rate_hz: float = 50.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 1000.0):
            raise ValueError(f"rate_hz must lie in [1, 1000], got {rate_hz}")
        self.vehicle = vehicle
        self.period = 1.0 / rate_hz
        self.clock = clock
        self.t0 = clock()
        self.last = self.t0
        self.ticks = 0
        self.overruns = 0
        self.stalls = 0
        self.lock = threading.Lock()  # held while a tick changes the state

    @property
    def sim_time(self) -> float:
        return self.vehicle.world.state.t

    def tick(self) -> Tick:
        now = self.clock()
        dt = now - self.last
        self.last = now
        v = self.vehicle
        with self.lock:
            t = v.world.state.t
            v.poll(t)
            cmd = v.command(t)
            if dt > MAX_CATCH_UP:
                self.stalls += 1
                v.world.state = BodyState(v.world.state.position, v.world.state.water_velocity,
                                          now - self.t0)
                dt = 0.0
            started = v.world.advance(dt, cmd) if dt > 0.0 else False
            v.send_due(v.world.state.t)
        self.ticks += 1
        return Tick(v.world.state.t, started)

    def run(self, stop: threading.Event, on_tick: Callable[[Tick], None] | None = None,
            max_ticks: int | None = None) -> None:
        """Tick until ``stop`` is set (or ``max_ticks``)."""
        k = 0
        limit = max_ticks if max_ticks is not None else 2**62
        while not stop.is_set() and k < limit:
            k += 1
            tk = self.tick()
            if on_tick is not None:
                on_tick(tk)
            deadline = self.t0 + k * self.period
            delay = deadline - self.clock()
            if delay < 0.0:
                self.overruns += 1
                if delay < -10 * self.period:  # far behind: re-anchor instead of bursting
                    k = int((self.clock() - self.t0) / self.period)
                continue
            stop.wait(delay)
