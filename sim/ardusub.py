"""The simulated vehicle as a ground station sees it: an ArduSub autopilot over MAVLink 2.

:class:`World` is the physical side (kinematics, current, map; pure), :class:`ArduSub` the
autopilot side (modes, arming, setpoints, telemetry streams, parameters; MAVLink IO through
:mod:`protocol.mavlink`), and :class:`SimLoop` runs both at a fixed rate with sim time equal to
wall time.

ArduSub behaviour reproduced here (compared with the real ArduSub SITL, answer by answer, in
tests/ardusub/test_conformance.py; the table is docs/conformance.md):

* HEARTBEAT at 1 Hz as MAV_TYPE_SUBMARINE / MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode as ArduSub
  computes it, custom_mode from ArduSub's mode table; boots in MANUAL, disarmed; STATUSTEXT
  "ArduPilot Ready".
* A position estimate only ``ekf_delay`` [s] after boot (ArduSub's EKF takes ~30-40 s): then
  STATUSTEXT "EKF3 IMU0 origin set", GPS_GLOBAL_ORIGIN and HOME_POSITION (home = where the
  vehicle is; reset on arming). Before it GUIDED (and AUTO, POSHOLD, CIRCLE) is refused with
  MAV_RESULT_FAILED and "Mode change failed: GUIDED requires position"; an unknown mode gets
  MAV_RESULT_FAILED and "No such mode N".
* COMMAND_LONG: DO_SET_MODE, COMPONENT_ARM_DISARM ("Arming motors" / "Disarming motors"; arming
  when armed or disarming when disarmed is ACCEPTED, param1 other than 0/1 UNSUPPORTED),
  SET_MESSAGE_INTERVAL, REQUEST_MESSAGE (streams, HEARTBEAT, AUTOPILOT_VERSION, HOME_POSITION
  and GPS_GLOBAL_ORIGIN once set; others FAILED), REQUEST_AUTOPILOT_CAPABILITIES,
  GET_HOME_POSITION, DO_SEND_BANNER (the banner "ArduSub V4.7.0-dev (uuvsim)", "Frame:
  VECTORED" is also sent on PARAM_REQUEST_LIST, as ArduPilot does); any other command
  MAV_RESULT_UNSUPPORTED. Commands are taken from any system id that targets this vehicle
  (or broadcasts); packets with the vehicle's own system and component ids are dropped as
  loopback, as ArduPilot's routing does. SET_MODE is acknowledged like ArduPilot does
  (COMMAND_ACK with command = 11). REQUEST_DATA_STREAM sets stream rates (no ack).
* Parameters (:data:`ARDUSUB_PARAMS`: ArduSub's names, defaults and types): PARAM_REQUEST_LIST,
  PARAM_REQUEST_READ (by index, or by name answered with index 65535), PARAM_SET answered with
  the value in force; unknown names and NaN values get no answer, as in ArduPilot.
* MAVLink FTP: no files; every request is answered NAK (UnknownCommand) at once, so that a
  ground station that tries it (MAVProxy's ``param fetch``) falls back to the parameter protocol.
* Mission protocol, download only: MISSION_COUNT 1 once home is set (0 before), item 0 is home
  (MISSION_ITEM_INT or MISSION_ITEM); fence and rally lists are empty; uploads are refused.
* GCS failsafe on FS_GCS_ENABLE (1 warn, 2 disarm, 3 ALT_HOLD, 4 SURFACE): after a HEARTBEAT
  (or MANUAL_CONTROL / RC_CHANNELS_OVERRIDE) from system MAV_GCS_SYSID (255) was seen and none
  for FS_GCS_TIMEOUT (5 s), while armed; "MYGCS: 255, heartbeat lost" at most every 30 s
  (not in the first 30 s after boot, as ArduSub), "GCS Failsafe Cleared" when it returns.
* SET_POSITION_TARGET_LOCAL_NED is taken in GUIDED (armed or not; it moves the vehicle only
  when armed) when addressed to this system or broadcast (target 0, as ArduPilot's routing),
  as a velocity target when ArduSub would read it as one
  (:func:`protocol.mavlink.ardusub_velocity_mask`: 3527, 4039, 1479, 2503, ...) in
  MAV_FRAME_LOCAL_NED, LOCAL_OFFSET_NED, BODY_NED, BODY_OFFSET_NED or BODY_FRD (body frames
  rotated by the heading when received), with finite values; yaw and yaw rate, when given,
  turn the vehicle (yaw at ATC_SLEW_YAW), otherwise the heading is held. Everything else is
  counted and ignored. After :data:`protocol.mavlink.GUIDED_VEL_TIMEOUT` (3 s) without a
  setpoint the commanded velocity is zero.
* What the setpoint means is the scenario's ``[vehicle] velocity_semantics`` (:class:`World`):
  ``over_ground`` (default), ArduSub GUIDED's over-ground target tracked by its PI loop
  (sim.autopilot, sim.hydro), or ``water_relative``, a velocity **through the water** [m/s] (no
  over-ground velocity loop: rejecting the current is the controller's job, paper eqs. 4-5).
* SERVO_OUTPUT_RAW: the 6 thruster PWMs of the vectored frame (servo1..6, the rest 0), by
  default at 2 Hz (in ArduPilot's RC_CHANNELS stream group, SRx_RC_CHAN / MAV_DATA_STREAM_RC_CHANNELS;
  the 2 Hz default is this simulator's, not checked against ArduSub SITL's), faster on
  SET_MESSAGE_INTERVAL.
* With a simulated DVL (``[sim] dvl_rate_hz`` > 0) its water track as the project's DEBUG_VECT
  ``DVL_WATER`` (:func:`protocol.mavlink.dvl_water_track`: body frame, [m/s]) at that rate,
  only while it has water lock.
* SYS_STATUS with the sensors this vehicle has, present/enabled/healthy as ArduSub reports them
  (geofence healthy: no breach; AHRS and pre-arm healthy once the EKF is ready).
* With a signing key, unsigned or wrongly signed packets (setpoints and commands alike) are
  refused by pymavlink's signing layer and counted; replays are refused by its timestamps.
* Several links (:class:`Link`), as ArduSub's serial ports: one handler for all of them, so a
  command obeyed on one is obeyed on any (same rules, same signing); a reply (COMMAND_ACK, a
  PARAM_REQUEST_READ/LIST or mission answer, a requested message, the banner) goes to the link
  the request came from; HEARTBEAT, the telemetry streams, STATUSTEXT and a PARAM_SET's new
  value go to every link; stream rates (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM) are per link,
  as ArduPilot's per channel. Messages are not routed from one link to another (ArduPilot
  forwards e.g. one link's HEARTBEATs to the others).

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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from protocol import mavlink as ml
from protocol.messages import DEFAULT_VELOCITY_SEMANTICS, VELOCITY_SEMANTICS, VelocitySemantics
from sim import hydro
from sim.currents import CurrentField
from sim.physics import BodyState, ObstacleMap, StepResult, step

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
    ml.SERVO_OUTPUT_RAW: 0.5,
}
#: REQUEST_DATA_STREAM stream id -> messages (ArduPilot's grouping).
DATA_STREAMS: dict[int, tuple[int, ...]] = {
    mav2.MAV_DATA_STREAM_RAW_SENSORS: (ml.TELEMETRY["SCALED_PRESSURE2"],),
    mav2.MAV_DATA_STREAM_EXTENDED_STATUS: (ml.TELEMETRY["SYS_STATUS"],),
    mav2.MAV_DATA_STREAM_POSITION: (ml.TELEMETRY["LOCAL_POSITION_NED"], ml.TELEMETRY["GLOBAL_POSITION_INT"]),
    mav2.MAV_DATA_STREAM_EXTRA1: (ml.TELEMETRY["ATTITUDE"],),
    mav2.MAV_DATA_STREAM_EXTRA2: (ml.TELEMETRY["VFR_HUD"],),
    mav2.MAV_DATA_STREAM_RC_CHANNELS: (ml.SERVO_OUTPUT_RAW,),
}
MIN_INTERVAL = 0.01  # [s] fastest stream (the loop runs at 50 Hz, so 20 ms in practice)
HEARTBEAT_PERIOD = 1.0  # [s]
MAX_MESSAGES_PER_POLL = 500
MAX_SUBSTEP = 0.02  # [s] physics substep
MAX_CATCH_UP = 2.0  # [s] a longer stall is skipped (counted), not integrated


# --------------------------------------------------------------------------- physics side
@dataclass(frozen=True, slots=True)
class DvlSpec:
    """A simulated DVL's water track: ``rate_hz`` (0: no DVL), white noise of 1-sigma ``noise``
    [m/s] per body axis, and the sim-time windows ``lock_loss`` [(start, end)] [s] without water
    lock (nothing is sent then)."""

    rate_hz: float = 0.0
    noise: float = 0.01
    lock_loss: tuple[tuple[float, float], ...] = ()

    def locked(self, t: float) -> bool:
        return not any(a <= t < b for a, b in self.lock_loss)


@dataclass(slots=True)
class World:
    """The vehicle in its water: kinematics, the current and the map.

    Positions [m] in the map frame of the scenario's dimension; ``depth`` [m] is the constant
    depth of a 2D scenario.

    ``semantics`` says what a velocity setpoint is (scenario ``[vehicle] velocity_semantics``):

    * ``water_relative``: a velocity through the water followed with the first-order response of
      :mod:`sim.physics` (``tau``, ``max_speed``); the current is added (the paper's vehicle);
    * ``over_ground``: ArduSub GUIDED's over-ground target, tracked by :class:`sim.hydro.ArduSubVehicle`
      (ArduSub's PI velocity loop on the vectored SITL body: bounded thrust, quadratic drag on the
      water-relative velocity); a current is a disturbance that the loop's integrator absorbs with
      a lag, and one stronger than the thrust can hold pushes the vehicle away. ``tau`` and
      ``max_speed`` do not apply. While not engaged (disarmed, or not in GUIDED) the thrusters are
      neutral and the vehicle drifts with the water.

    ``pwm`` are the thruster PWMs [us] of the vectored frame (servo1..6): the autopilot's outputs
    (``over_ground``), or for ``water_relative`` the PWMs whose thrust balances the drag on the
    present water velocity (:func:`sim.hydro.pwm_for_force`, the thrust model inverted).
    """

    grid: ObstacleMap
    current: CurrentField
    state: BodyState
    tau: float = 0.5  # [s]
    max_speed: float = 2.0  # [m/s] through the water
    depth: float = 2.0  # [m] 2D only
    ground_velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))
    collisions: int = 0
    in_contact: bool = False
    semantics: VelocitySemantics = DEFAULT_VELOCITY_SEMANTICS
    yaw: float = 0.0  # [rad] heading (set by the autopilot side)
    dvl: DvlSpec = field(default_factory=DvlSpec)
    seed: int = 0
    engaged: bool = False  # the autopilot flies the setpoint (the last advance said so)
    vehicle: hydro.ArduSubVehicle | None = None
    rng: np.random.Generator = field(init=False)

    def __post_init__(self) -> None:
        if self.semantics not in VELOCITY_SEMANTICS:
            raise ValueError(f"semantics must be one of {', '.join(VELOCITY_SEMANTICS)}, "
                             f"got {self.semantics!r}")
        self.semantics = VelocitySemantics(self.semantics)
        self.rng = np.random.default_rng(self.seed)
        if self.semantics == VelocitySemantics.OVER_GROUND and self.vehicle is None:
            p = np.zeros(3)
            p[: self.ndim] = self.state.position
            if self.ndim == 2:
                p[2] = self.depth
            self.vehicle = hydro.ArduSubVehicle(hydro.HydroState.at(p, yaw=self.yaw))

    @property
    def ndim(self) -> int:
        return int(self.state.position.shape[0])

    def current_now(self) -> np.ndarray:
        return self.current.current_at(self.state.position, self.state.t)

    def advance(self, dt: float, v_cmd: np.ndarray, engaged: bool = True) -> bool:
        """Integrate ``dt`` [s] in substeps of at most :data:`MAX_SUBSTEP` under the setpoint
        ``v_cmd`` [m/s] (read as ``semantics`` says; ``engaged``: the autopilot is flying it,
        over_ground only); True if a collision started during it."""
        n = max(1, math.ceil(dt / MAX_SUBSTEP - 1e-9))
        h = dt / n
        started = False
        self.engaged = bool(engaged)
        for _ in range(n):
            if self.vehicle is not None:
                r = self._step_over_ground(h, v_cmd, engaged)
            else:
                r = step(self.state, h, v_cmd, self.current_now(), tau=self.tau,
                         max_speed=self.max_speed, grid=self.grid)
            self.state, self.ground_velocity = r.state, r.ground_velocity
            if r.collided and not self.in_contact:
                self.collisions += 1
                started = True
            self.in_contact = r.collided
        return started

    def _step_over_ground(self, h: float, v_cmd: np.ndarray, engaged: bool) -> StepResult:
        veh = self.vehicle
        assert veh is not None
        c = np.zeros(3)
        c[: self.ndim] = self.current_now()
        veh.state = hydro.HydroState(veh.state.position, veh.state.velocity, self.yaw, veh.state.t)
        if engaged:
            target = np.zeros(3)
            target[: self.ndim] = np.asarray(v_cmd, dtype=float)[: self.ndim]
            veh.update(target, c, h)
        else:
            veh.autopilot.reset()
            veh.pwm = (veh.hydro.pwm_neutral,) * 6
            veh.state = hydro.step(veh.state, h, veh.pwm, c, veh.hydro)
        hs = veh.state
        if self.ndim == 2 and not (engaged and self.depth >= veh.hydro.height):
            # a 2D vehicle stays at its depth. Flying fully submerged, ArduSub's depth hold keeps it
            # there (within millimetres) with the thrust that balances its buoyancy, the thrust
            # model's vertical bias; pinned there kinematically it would show no such thrust, and
            # the estimator read the missing 0.63 N as a vertical current of about 0.1 m/s.
            # Disengaged, or at the surface, it is pinned.
            hs = hydro.HydroState(np.array([hs.position[0], hs.position[1], self.depth]),
                                  np.array([hs.velocity[0], hs.velocity[1], 0.0]), hs.yaw, hs.t)
        p0 = self.state.position
        p1 = hs.position[: self.ndim].copy()
        v = hs.velocity[: self.ndim].copy()
        hit, p_stop = self.grid.trace(p0, p1)
        if hit:
            p1 = p_stop
            v = np.zeros(self.ndim)
            pos = hs.position.copy()
            pos[: self.ndim] = p1
            hs = hydro.HydroState(pos, np.zeros(3), hs.yaw, hs.t)
        veh.state = hs
        water = v - c[: self.ndim]
        return StepResult(BodyState(position=p1, water_velocity=water, t=self.state.t + h), v, hit)

    @property
    def pwm(self) -> tuple[int, ...]:
        """The thruster PWMs [us] servo1..6 now (class docstring)."""
        if self.vehicle is not None:
            return tuple(self.vehicle.pwm)
        if not self.engaged:  # disarmed or not flying: ArduSub's motors sit at neutral
            return (1500,) * 6
        w = np.zeros(3)
        w[: self.ndim] = self.state.water_velocity
        u = hydro.rotation(self.yaw).T @ w  # body forward, right, down
        return hydro.pwm_for_force(hydro.drag_force(u) + hydro.rest_force())

    def dvl_water_track(self) -> tuple[float, float, float] | None:
        """A DVL water-track sample now: the body-frame velocity through the water [m/s] with the
        DVL's noise, or None without water lock."""
        if not self.dvl.locked(self.state.t):
            return None
        w = np.zeros(3)
        w[: self.ndim] = self.state.water_velocity
        u = hydro.rotation(self.yaw).T @ w + self.rng.normal(0.0, self.dvl.noise, 3)
        return (float(u[0]), float(u[1]), float(u[2]))

    def ned(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Position [m] and velocity over ground [m/s] as 3D NED (2D: constant depth)."""
        p, v = self.state.position, self.ground_velocity
        if self.ndim == 2:
            return (float(p[0]), float(p[1]), self.depth), (float(v[0]), float(v[1]), 0.0)
        return (float(p[0]), float(p[1]), float(p[2])), (float(v[0]), float(v[1]), float(v[2]))


# --------------------------------------------------------------------------- autopilot side
#: The parameters a companion computer or ground station reads, with the defaults and
#: PARAM_VALUE types of ArduSub 4.7.0-dev SITL with ArduPilot's sub.parm (read off the real
#: SITL, docs/conformance.md). MAV_SYSID is refused by PARAM_SET (ArduSub applies it at reboot).
ARDUSUB_PARAMS: dict[str, tuple[float, int]] = {
    "MAV_SYSID": (1.0, ml.PARAM_INT16),
    "MAV_GCS_SYSID": (255.0, ml.PARAM_INT16),
    "FRAME_CONFIG": (1.0, ml.PARAM_INT8),  # vectored (BlueROV2)
    "ARMING_CHECK": (448.0, ml.PARAM_INT32),
    "FS_GCS_ENABLE": (2.0, ml.PARAM_INT8),  # 0 off, 1 warn, 2 disarm, 3 depth hold, 4 surface
    "FS_GCS_TIMEOUT": (5.0, ml.PARAM_REAL32),  # [s]
    "FS_PILOT_INPUT": (2.0, ml.PARAM_INT8),
    "FS_PILOT_TIMEOUT": (3.0, ml.PARAM_REAL32),  # [s]
    "FS_EKF_ACTION": (0.0, ml.PARAM_INT8),
    "FS_EKF_THRESH": (0.8, ml.PARAM_REAL32),
    "FS_LEAK_ENABLE": (1.0, ml.PARAM_INT8),
    "FS_PRESS_ENABLE": (0.0, ml.PARAM_INT8),
    "FS_TEMP_ENABLE": (0.0, ml.PARAM_INT8),
    "FS_TERRAIN_ENAB": (0.0, ml.PARAM_INT8),
    "FS_THR_ENABLE": (0.0, ml.PARAM_INT8),
    "FS_CRASH_CHECK": (0.0, ml.PARAM_INT8),
    "WPNAV_SPEED": (100.0, ml.PARAM_REAL32),  # [cm/s]
    "WPNAV_SPEED_UP": (250.0, ml.PARAM_REAL32),
    "WPNAV_SPEED_DN": (150.0, ml.PARAM_REAL32),
    "WPNAV_ACCEL": (250.0, ml.PARAM_REAL32),  # [cm/s^2]
    "WPNAV_ACCEL_Z": (100.0, ml.PARAM_REAL32),
    "WPNAV_RADIUS": (200.0, ml.PARAM_REAL32),  # [cm]
    "PSC_POSXY_P": (2.5, ml.PARAM_REAL32),
    "PSC_POSZ_P": (3.0, ml.PARAM_REAL32),
    "PSC_VELXY_P": (5.0, ml.PARAM_REAL32),
    "PSC_VELXY_I": (0.5, ml.PARAM_REAL32),
    "PSC_VELXY_D": (0.8, ml.PARAM_REAL32),
    "PSC_VELXY_IMAX": (1000.0, ml.PARAM_REAL32),
    "PSC_VELZ_P": (8.0, ml.PARAM_REAL32),
    "PSC_ACCZ_P": (2.0, ml.PARAM_REAL32),
    "PSC_ACCZ_I": (4.0, ml.PARAM_REAL32),
    "PSC_JERK_XY": (5.0, ml.PARAM_REAL32),
    "PSC_JERK_Z": (8.0, ml.PARAM_REAL32),
    "PILOT_SPEED": (200.0, ml.PARAM_INT16),  # [cm/s]
    "PILOT_SPEED_UP": (200.0, ml.PARAM_INT16),
    "PILOT_SPEED_DN": (0.0, ml.PARAM_INT16),
    "PILOT_ACCEL_Z": (200.0, ml.PARAM_INT16),
    "ATC_SLEW_YAW": (6000.0, ml.PARAM_REAL32),  # [cdeg/s] how fast a yaw target is approached
    "SURFACE_DEPTH": (-10.0, ml.PARAM_REAL32),  # [cm]
    "BARO_SPEC_GRAV": (1.0, ml.PARAM_REAL32),  # fresh water
    "MIS_TOTAL": (0.0, ml.PARAM_INT16),  # mission items stored (1 once home is set)
}
READ_ONLY_PARAMS = frozenset({"MAV_SYSID", "MIS_TOTAL"})
_INT_RANGE = {ml.PARAM_INT8: (-128, 127), ml.PARAM_INT16: (-32768, 32767),
              ml.PARAM_INT32: (-(2**31), 2**31 - 1)}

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
class Link:
    """One MAVLink endpoint of the vehicle, as one of ArduSub's serial ports (a GCS_MAVLINK
    channel): its pymavlink connection ``conn``, a ``name`` for status (its connection string),
    and its own stream intervals [s] and due times (ArduPilot keeps SRx_ rates and
    SET_MESSAGE_INTERVAL per channel)."""

    conn: Any
    name: str = ""
    intervals: dict[int, float] = field(default_factory=dict)
    next_due: dict[int, float] = field(default_factory=dict)
    counts: Counter[str] = field(default_factory=Counter)


def default_params(system_id: int, max_speed: float | None = None) -> dict[str, float]:
    """ArduSub's values of :data:`ARDUSUB_PARAMS` (``MAV_SYSID`` = ``system_id``).

    ``max_speed`` is accepted for compatibility and unused: the simulated vehicle's speed limit
    is the scenario's ``[vehicle] max_speed`` through the water, not WPNAV_SPEED."""
    out = {k: v for k, (v, _t) in ARDUSUB_PARAMS.items()}
    out["MAV_SYSID"] = float(system_id)
    return out


class ArduSub:
    """ArduSub's MAVLink face over ``conn`` (a pymavlink connection from protocol.mavlink.connect,
    a :class:`Link`, or a sequence of them: one per endpoint, the first the companion's),
    driving ``world``. Call :meth:`poll` then :meth:`command` and :meth:`send_due` each tick;
    ``now`` is sim time [s] since boot.

    ``ekf_delay`` [s]: until then the vehicle has no position estimate (as ArduSub's EKF for
    its first ~30-40 s): GUIDED is refused, no home is set. ``origin`` [deg] is the local
    frame's origin (the EKF origin), ``origin_alt`` [m] its altitude.
    """

    def __init__(self, conn: object | Sequence[object], world: World, *, system_id: int = ml.VEHICLE_SYSTEM,
                 component_id: int = ml.VEHICLE_COMPONENT, origin: tuple[float, float] = (47.0, 8.0),
                 signed: bool = False, ekf_delay: float = 0.0, origin_alt: float = 0.0) -> None:
        if not (math.isfinite(ekf_delay) and ekf_delay >= 0.0):
            raise ValueError(f"ekf_delay must be a number of seconds >= 0, got {ekf_delay}")
        conns = list(conn) if isinstance(conn, (list, tuple)) else [conn]
        if not conns:
            raise ValueError("ArduSub needs at least one link")
        self.links = [c if isinstance(c, Link) else Link(c) for c in conns]
        self.world = world
        self.system_id = system_id
        self.component_id = component_id
        self.origin = origin
        self.origin_alt = float(origin_alt)
        self.signed = signed
        self.ekf_delay = float(ekf_delay)
        self.ekf_ready = False  # set by update() once now >= ekf_delay
        self.mode = "MANUAL"
        self.armed = False
        self.setpoint = np.zeros(3)  # NED [m/s] through the water
        self.setpoint_time = -math.inf  # [s] sim time of the last accepted setpoint
        self.yaw_target: float | None = None  # [rad] given by the last velocity target
        self.yaw_rate_target: float | None = None  # [rad/s]
        self.params = default_params(system_id)
        self.param_types = {k: t for k, (_v, t) in ARDUSUB_PARAMS.items()}
        self.streams: dict[int, float] = dict(DEFAULT_INTERVALS)  # what can stream, default interval [s]
        if world.dvl.rate_hz > 0.0:
            self.streams[ml.DEBUG_VECT] = 1.0 / world.dvl.rate_hz
        for link in self.links:
            link.intervals = dict(self.streams)
        self._source: Link | None = None  # the link of the message being handled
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
    def conn(self) -> Any:
        """The first link's connection (the companion's)."""
        return self.links[0].conn

    @property
    def intervals(self) -> dict[int, float]:
        """The first link's stream intervals [s]."""
        return self.links[0].intervals

    def poll(self, now: float, limit: int = MAX_MESSAGES_PER_POLL) -> int:
        """Handle up to ``limit`` waiting messages of each link; returns how many were read."""
        return sum(self._poll_link(link, now, limit) for link in self.links)

    def _poll_link(self, link: Link, now: float, limit: int) -> int:
        n = 0
        for n in range(1, limit + 1):
            try:
                msg = link.conn.recv_match(blocking=False, timeout=0.01)
            except (OSError, ml.MAVError) as exc:
                self.counts["receive_errors"] += 1
                log.warning("MAVLink receive failed on %s: %s", link.name or "link", exc)
                return n
            if msg is None:
                return n - 1
            try:
                self.handle(msg, now, link)
            except Exception:  # a message must never stop the vehicle: count, log, go on
                self.counts["handler_errors"] += 1
                log.exception("failed to handle %s", msg.get_type())
        return n

    def handle(self, msg: ml.Message, now: float, link: Link | None = None) -> None:
        """Handle ``msg``, received on ``link`` (default: the first), where replies go."""
        source = self.links[0] if link is None else link
        source.counts["received"] += 1
        self._source = source
        try:
            self._handle(msg, now)
        finally:
            self._source = None

    def _handle(self, msg: ml.Message, now: float) -> None:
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

    def _for_me(self, msg: ml.Message, *, allow_broadcast: bool) -> bool:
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

    def _on_heartbeat(self, msg: ml.Message, now: float) -> None:
        # only the ground station's heartbeat (MAV_GCS_SYSID) holds off the GCS failsafe,
        # whatever component or vehicle type it claims (GCS_MAVLINK::handle_heartbeat)
        if msg.get_srcSystem() == self.gcs_sysid:
            self.gcs_last_seen = now

    def _on_pilot_input(self, msg: ml.Message, now: float) -> None:
        # MANUAL_CONTROL / RC_CHANNELS_OVERRIDE from the GCS also count as its heartbeat
        if msg.get_srcSystem() == self.gcs_sysid:
            self.gcs_last_seen = now
        self.counts["pilot_input_ignored"] += 1

    def _on_setpoint(self, msg: ml.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):  # ArduPilot's routing takes broadcasts
            return
        if self.mode != "GUIDED":  # ArduSub takes targets in GUIDED, armed or not
            self.counts["setpoint_not_guided_armed"] += 1
            return
        try:
            target = ml.parse_velocity_target(msg)
        except ml.MavlinkError as exc:
            self.counts["setpoint_rejected"] += 1
            log.debug("setpoint rejected: %s", exc)
            return
        self.setpoint = np.array(target.velocity_ned(self.yaw))
        if self.world.ndim == 2:
            self.setpoint[2] = 0.0
        if target.yaw is not None:
            self.yaw_target = _wrap(target.yaw + (self.yaw if target.yaw_relative else 0.0))
        else:
            self.yaw_target = None
        self.yaw_rate_target = target.yaw_rate
        self.setpoint_time = now
        self.counts["setpoints"] += 1

    def text(self, severity: int, text: str) -> None:
        """STATUSTEXT to every listener (ArduPilot's gcs().send_text)."""
        self.send(ml.statustext(severity, text))
        self.counts["statustext"] += 1

    def _ack(self, msg: ml.Message, command: int, result: int) -> None:
        self.reply(ml.command_ack(command, result, msg.get_srcSystem(), msg.get_srcComponent()))
        self.counts[f"ack_{ml.result_name(result)[len('MAV_RESULT_'):].lower()}"] += 1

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
        self.yaw_target = self.yaw_rate_target = None
        self.mode = name
        self.next_heartbeat = now  # ArduSub sends its HEARTBEAT at once on a mode change
        return True

    def _set_mode(self, custom_mode: int, now: float) -> int:
        name = ml.MODE_NAMES.get(int(custom_mode))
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
        self.text(mav2.MAV_SEVERITY_INFO, "Disarming motors")
        self.next_heartbeat = now

    def _on_command(self, msg: ml.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):
            return
        cmd = ml.parse_command(msg)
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

    def _on_set_mode(self, msg: ml.Message, now: float) -> None:
        if int(msg.target_system) != self.system_id:
            self.counts["wrong_target"] += 1
            return
        ok = int(msg.base_mode) & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        result = self._set_mode(int(msg.custom_mode), now) if ok else int(mav2.MAV_RESULT_DENIED)
        self._ack(msg, mav2.MAVLINK_MSG_ID_SET_MODE, result)

    def _on_request_data_stream(self, msg: ml.Message, now: float) -> None:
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
        msg = ml.typed_param_value(name, self.params[name], self.param_types.get(name, ml.PARAM_REAL32),
                                   ml.PARAM_INDEX_BY_NAME if index is None else index, len(self.params))
        if to_all:
            self.send(msg)
        else:
            self.reply(msg)

    def banner(self) -> None:
        """ArduPilot's send_banner: firmware and frame (on PARAM_REQUEST_LIST, DO_SEND_BANNER), on
        the asking link (GCS_MAVLINK::send_text of that channel)."""
        for text in (BANNER, "Frame: VECTORED"):
            self.reply(ml.statustext(mav2.MAV_SEVERITY_INFO, text))
            self.counts["statustext"] += 1

    def _on_param_request_list(self, msg: ml.Message, now: float) -> None:
        if self._for_me(msg, allow_broadcast=True):
            self.banner()
            for i, name in enumerate(self.params):
                self._send_param(name, i)

    def _on_param_request_read(self, msg: ml.Message, now: float) -> None:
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
        name = ml.param_id(msg.param_id)
        if name in self.params:
            self._send_param(name)
        else:
            self.counts["unknown_param"] += 1  # ArduPilot does not answer

    def _on_param_set(self, msg: ml.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):
            return
        name = ml.param_id(msg.param_id)
        if name not in self.params:
            self.counts["unknown_param"] += 1  # ArduPilot does not answer
            return
        value = float(msg.param_value)
        if not math.isfinite(value):
            self.counts["param_refused"] += 1  # ArduPilot ignores NaN and infinity silently
            return
        if name not in READ_ONLY_PARAMS:
            rng = _INT_RANGE.get(self.param_types.get(name, ml.PARAM_REAL32))
            if rng is not None:
                value = float(min(max(round(value), rng[0]), rng[1]))
            self.params[name] = float(np.float32(value))
        self._send_param(name, to_all=True)  # the value now in force, to every link (ArduPilot's notify)

    # ----------------------------------------------------------------- mission (home only)
    def _on_mission_request_list(self, msg: ml.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):
            return
        mtype = int(getattr(msg, "mission_type", 0))
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype not in _MISSION_TYPES:
            self.reply(ml.mission_ack(*src, mav2.MAV_MISSION_UNSUPPORTED, mtype))
            return
        count = (1 if self.home is not None else 0) if mtype == mav2.MAV_MISSION_TYPE_MISSION else 0
        self.reply(ml.mission_count(*src, count, mtype))

    def _on_mission_request(self, msg: ml.Message, now: float) -> None:
        if not self._for_me(msg, allow_broadcast=True):
            return
        mtype = int(getattr(msg, "mission_type", 0))
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype != mav2.MAV_MISSION_TYPE_MISSION or int(msg.seq) != 0:
            self.reply(ml.mission_ack(*src, mav2.MAV_MISSION_INVALID_SEQUENCE, mtype))
            return
        latlon, alt = self._home_global()
        if msg.get_type() == "MISSION_REQUEST_INT":
            self.reply(ml.home_mission_item_int(*src, latlon, alt))
        else:
            self.reply(ml.home_mission_item(*src, latlon, alt))

    def _on_mission_upload(self, msg: ml.Message, now: float) -> None:
        if self._for_me(msg, allow_broadcast=True):
            self.counts["mission_refused"] += 1  # no AUTO here: no missions to store
            self.reply(ml.mission_ack(msg.get_srcSystem(), msg.get_srcComponent(),
                                     mav2.MAV_MISSION_UNSUPPORTED, int(getattr(msg, "mission_type", 0))))

    def _on_mission_ack(self, msg: ml.Message, now: float) -> None:
        self.counts["mission_ack"] += 1

    def _on_ftp(self, msg: ml.Message, now: float) -> None:
        if int(msg.target_system) not in (0, self.system_id):
            self.counts["wrong_target"] += 1
            return
        reply = ml.ftp_reply(msg)
        if reply is not None:
            self.counts["ftp_refused"] += 1
            self.reply(reply)

    _handlers: dict[str, Callable[[ArduSub, ml.Message, float], None]] = {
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
    def update(self, now: float) -> None:
        """Once per tick, before :meth:`send_due`: boot text, the EKF becoming ready, the GCS
        failsafe and the heading."""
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
        return ml.ned_to_latlon(self.origin, self.home[0], self.home[1]), self.origin_alt - self.home[2]

    # ----------------------------------------------------------------- control
    def _target_active(self, now: float) -> bool:
        return (self.mode == "GUIDED" and self.armed
                and now - self.setpoint_time <= ml.GUIDED_VEL_TIMEOUT)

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

    # ----------------------------------------------------------------- send
    def _send_on(self, link: Link, msg: ml.Message) -> None:
        try:
            link.conn.mav.send(msg)
            self.counts["sent"] += 1
            link.counts["sent"] += 1
        except OSError as exc:  # nobody listening yet, network down: telemetry is best effort
            self.counts["send_errors"] += 1
            link.counts["send_errors"] += 1
            log.debug("MAVLink send failed on %s: %s", link.name or "link", exc)

    def send(self, msg: ml.Message) -> None:
        """``msg`` to every link (ArduPilot's gcs().send_*)."""
        for link in self.links:
            self._send_on(link, msg)

    def reply(self, msg: ml.Message) -> None:
        """``msg`` to the link of the message being handled (every link outside a handler)."""
        if self._source is None:
            self.send(msg)
        else:
            self._send_on(self._source, msg)

    def send_due(self, now: float) -> None:
        """HEARTBEAT every second on every link and each link's streams at its intervals; ``now``
        sim time [s]."""
        if now >= self.next_heartbeat:
            self.send(ml.vehicle_heartbeat(self.mode, self.armed))
            self.next_heartbeat = now + HEARTBEAT_PERIOD
        for link in self.links:
            for mid, interval in list(link.intervals.items()):
                due = link.next_due.get(mid, now)
                if now >= due:
                    self._send_stream(mid, now, link)
                    nxt = due + interval
                    link.next_due[mid] = nxt if nxt > now else now + interval

    def sys_status(self) -> ml.Message:
        enabled = SENSORS_ENABLED_ALWAYS
        if self.mode in _Z_MODES:
            enabled |= mav2.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
        if self.mode in _XY_MODES:
            enabled |= mav2.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
        health = SENSORS_PRESENT if self.ekf_ready else SENSORS_PRESENT & ~_NEED_EKF
        return ml.vehicle_sys_status(SENSORS_PRESENT, enabled, health)

    def _send_stream(self, mid: int, now: float, link: Link | None = None) -> None:
        """Message ``mid`` as it is now, to ``link`` (None: every link); nothing when there is
        nothing to send (home not set, no DVL lock)."""
        msg = self._stream_message(mid, now)
        if msg is None:
            return
        if link is None:
            self.send(msg)
        else:
            self._send_on(link, msg)

    def _stream_message(self, mid: int, now: float) -> ml.Message | None:
        w = self.world
        t_ms = int(now * 1000)
        pos, vel = w.ned()
        heading = math.degrees(self.yaw) % 360.0
        if mid == mav2.MAVLINK_MSG_ID_HEARTBEAT:
            return ml.vehicle_heartbeat(self.mode, self.armed)
        if mid == mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return ml.autopilot_version(CAPABILITIES, custom_version=b"uuvsim\0\0",
                                        uid2=f"uuv-sim-{self.system_id}".encode())
        if mid == mav2.MAVLINK_MSG_ID_HOME_POSITION:
            if self.home is None:  # ArduSub sends nothing (but acknowledges) before home is set
                return None
            latlon, alt = self._home_global()
            return ml.home_position(latlon, alt, self.home, int(now * 1e6))
        if mid == mav2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN:
            if not self.ekf_ready:
                return None
            return ml.gps_global_origin(*self.origin, self.origin_alt, int(now * 1e6))
        if mid == ml.TELEMETRY["LOCAL_POSITION_NED"]:
            return ml.local_position_ned(t_ms, pos, vel)
        if mid == ml.TELEMETRY["ATTITUDE"]:
            return ml.attitude(t_ms, 0.0, 0.0, self.yaw)
        if mid == ml.TELEMETRY["SCALED_PRESSURE2"]:
            return ml.scaled_pressure2(t_ms, pos[2], 1000.0 * self.params["BARO_SPEC_GRAV"])
        if mid == ml.TELEMETRY["SYS_STATUS"]:
            return self.sys_status()
        if mid == ml.TELEMETRY["VFR_HUD"]:
            cmd = float(np.linalg.norm(self.command(now)))
            return ml.vfr_hud(float(np.linalg.norm(w.state.water_velocity)), math.hypot(vel[0], vel[1]),
                              heading, 100.0 * cmd / w.max_speed, -pos[2], -vel[2])
        if mid == ml.TELEMETRY["GLOBAL_POSITION_INT"]:
            return ml.global_position_int(t_ms, self.origin, pos, vel, heading)
        if mid == ml.SERVO_OUTPUT_RAW:
            return ml.servo_output_raw(int(now * 1e6), w.pwm)
        if mid == ml.DEBUG_VECT:
            track = w.dvl_water_track()
            return None if track is None else ml.dvl_water_track(int(now * 1e6), track)
        return None

    def stats(self) -> dict[str, int]:
        out = dict(self.counts)
        if self.signed:
            signing: Counter[str] = Counter()
            for link in self.links:
                signing.update(ml.signing_stats(link.conn))
            out.update({f"signing_{k}": v for k, v in signing.items()})
        return out

    def link_stats(self) -> list[dict[str, Any]]:
        """Per link: its name and what it received and sent."""
        return [{"name": link.name, **dict(link.counts)} for link in self.links]


def _wrap(a: float) -> float:
    """An angle [rad] in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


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
            v.world.yaw = v.yaw
            started = v.world.advance(dt, cmd, v.engaged()) if dt > 0.0 else False
            v.update(v.world.state.t)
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
