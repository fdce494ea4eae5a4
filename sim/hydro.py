"""ArduSub SITL's submarine physics for the vectored frame, as a pure model (numpy + stdlib).

Source: ArduPilot master 90700977 (2025-05-02, the ArduSub SITL build the tests run, ``$ARDUSUB_SITL``):
``libraries/SITL/SIM_Submarine.cpp`` / ``.h`` (``Submarine::calculate_forces``,
``calculate_drag_force``, ``calculate_buoyancy_acceleration``, ``frame_property``),
``libraries/SITL/SIM_Aircraft.cpp`` (``update_dynamics``, ``update_wind``) and
``libraries/AP_Motors/AP_Motors6DOF.cpp`` (``setup_motors`` SUB_FRAME_VECTORED,
``output_armed_stabilizing_vectored``, ``calc_thrust_to_pwm``).

Mixing (AP_Motors6DOF, vectored): motor ``i`` gets
``out_i = clip(roll r_i + pitch p_i + yaw y_i + throttle t_i + forward f_i + lateral l_i, -1, 1)``
with the factors of :data:`VECTORED_FACTORS`; on motors 1-4 the forward input is limited to
``1 - MOT_FV_CPLNG_K |throttle|`` for the "rear" thrusters of the direction of travel; the PWM is
``int(1500 + out * 400)`` [us] (MOT_PWM_MIN/MAX 1100/1900).

Thrust (SIM_Submarine): a PWM in (1000, 2000) outside the ESC deadzone [1475, 1525] gives
``o = (pwm - 1500) / 400`` and the thrust ``T = o |o| * 51.48`` [N] along the thruster's
``linear`` vector ``(forward, lateral, -throttle factor)`` of :data:`VECTORED_LINEAR` (body FRD).

Rigid body (SIM_Submarine + SIM_Aircraft::update_dynamics): translational only, attitude held level
at a fixed yaw (ArduSub's attitude controller holds it; the SITL thrusters add no yaw moment for pure
translation):

    a_ned = R(yaw) (F_thrust - F_drag) / weight + (0, 0, -b(z))                         [m/s^2]
    F_drag = rho A / 2 * Cd * u |u|   per body axis, u = R(yaw)^T (v - c)                  [N]

``weight`` 10.5 kg (SITL divides forces by it), ``rho`` 1023.6 kg/m^3, ``A = pi/4 (3 V / 4)^(2/3)``
[m^2] with ``V = 4/3 pi 0.2^3`` [m^3], ``Cd = (1.4, 1.8, 2.0)``; ``c`` is the water current [m/s]
NED (the direction SIM_WIND_DIR comes *from*: ``c = -SIM_WIND_SPD (cos dir, sin dir, 0)``,
SIM_Aircraft::update_wind); ``b(z)`` is the net buoyancy SIM_BUOYANCY / mass (mass = 500 kg/m^3 * V)
times the submerged fraction of the 0.254 m frame height (0 above the surface). Integrated like
SIM_Aircraft (semi-implicit Euler: ``v += a h``, ``p += v h``) with the fixed step ``h`` (1/400 s).
A current faster than the thrust can hold pushes the vehicle away.

A vehicle that is not its model (``[vehicle] hydro = FILE``, :mod:`sim.hydro_file`, docs/currents.md
"The vehicle file"): :class:`HydroParams` also holds per-axis added mass ``m_a`` [kg] and linear
drag ``d_l`` [N/(m/s)], an override of the quadratic coefficients ``k`` [N/(m/s)^2], a first-order
lag ``tau_T`` [s] and an efficiency ``eta_i`` per thruster, and a tether (a constant pull
``F_p`` [N] towards ``direction_deg`` plus quadratic drag ``k_t`` on the water-relative velocity)::

    T_i' = (eta_i T(pwm_i) - T_i) / tau_T                      (T_i = eta_i T(pwm_i) without lag)
    a_ned = R(yaw) [(sum_i T_i d_i - k u|u| - d_l u + R^T F_tether) / (weight + m_a)] + (0, 0, -b(z))
    F_tether = F_p (cos dir, sin dir, 0) - k_t |v - c| (v - c)

With the defaults (:data:`NOMINAL`) every extra term is zero and the numbers are SITL's exactly.

:class:`ArduSubVehicle` closes the loop with :class:`sim.autopilot.GuidedVelocity` (on the true
velocity: no EKF model). The paper's idealised first-order vehicle stays in :mod:`sim.physics`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from protocol.thrusters import VECTORED_FACTORS
from sim.autopilot import GRAVITY, GuidedParams, GuidedVelocity

Array = NDArray[np.float64]

#: AP_Motors6DOF ``forward_coupling_direction`` of motors 1..6.
FORWARD_COUPLING_DIRECTION = (-1, -1, 1, 1, 0, 0)
#: SIM_Submarine ``vectored_thrusters``: body force direction (forward, lateral, -throttle) per motor.
VECTORED_LINEAR: tuple[tuple[float, float, float], ...] = tuple(
    (f[4], f[5], -f[3]) for f in VECTORED_FACTORS)


@dataclass(frozen=True, slots=True)
class HydroParams:
    """SIM_Submarine ``frame_property`` and the SITL parameters it reads."""

    water_density: float = 1023.6  # [kg/m^3] SIM_Submarine::water_density
    sphere_radius: float = 0.2  # [m] equivalent_sphere_radius
    density: float = 500.0  # [kg/m^3] frame_property.density (mass = density * volume)
    weight: float = 10.5  # [kg] frame_property.weight: SITL divides thrust and drag by it
    thrust: float = 51.48  # [N] frame_property.thrust, one thruster at full output
    drag_cd: tuple[float, float, float] = (1.4, 1.8, 2.0)  # linear_drag_coefficient (body x, y, z)
    height: float = 0.254  # [m] frame_property.height
    buoyancy: float = 1.0  # [N] SIM_BUOYANCY (default 1)
    deadzone: tuple[int, int] = (1475, 1525)  # [us] ESC deadzone (zero thrust inside, inclusive)
    pwm_valid: tuple[int, int] = (1000, 2000)  # [us] a PWM must lie strictly inside
    pwm_neutral: int = 1500  # [us]
    pwm_range: float = 400.0  # [us] MOT_PWM_MAX - 1500 = 1500 - MOT_PWM_MIN
    fv_coupling: float = 1.0  # MOT_FV_CPLNG_K
    step: float = 0.0025  # [s] integration step (ArduSub loop, 400 Hz)
    max_substeps: int = 40_000  # bound on the substeps of one call (100 s at 400 Hz)
    # a vehicle that is not its model (module docstring); the defaults add nothing
    drag_quadratic: tuple[float, float, float] | None = None  # [N/(m/s)^2] k per body axis, None: from Cd
    drag_linear: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [N/(m/s)] per body axis
    added_mass: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [kg] per body axis
    thrust_lag: float = 0.0  # [s] first-order time constant of each thruster's thrust (0: none)
    efficiency: tuple[float, ...] = (1.0,) * 6  # thrust multiplier per thruster, servo order
    tether_pull: float = 0.0  # [N] constant horizontal pull
    tether_direction_deg: float = 0.0  # [deg] towards which it pulls, from north towards east
    tether_drag: float = 0.0  # [N/(m/s)^2] on the water-relative velocity
    name: str = "nominal"

    @property
    def nominal(self) -> bool:
        """No term beyond SITL's (the lag, tether, added mass and efficiencies are all neutral)."""
        return (self.thrust_lag == 0.0 and self.tether_pull == 0.0 and self.tether_drag == 0.0
                and not any(self.added_mass) and not any(self.drag_linear)
                and all(e == 1.0 for e in self.efficiency))

    def tether_force(self, water_velocity: Array) -> Array:
        """The tether's force [N] NED on the vehicle moving at ``water_velocity`` [m/s] NED through
        the water (module docstring)."""
        d = math.radians(self.tether_direction_deg)
        f = np.array([self.tether_pull * math.cos(d), self.tether_pull * math.sin(d), 0.0])
        if self.tether_drag:
            f -= self.tether_drag * float(np.linalg.norm(water_velocity)) * water_velocity
        return f

    @property
    def volume(self) -> float:
        """[m^3] 4/3 pi r^3."""
        return 4.0 * math.pi * self.sphere_radius ** 3 / 3.0

    @property
    def mass(self) -> float:
        """[kg] frame_property.mass (16.76 kg), used for the buoyancy."""
        return self.volume * self.density

    @property
    def area(self) -> float:
        """[m^2] equivalent_sphere_area = pi/4 (3 V / 4)^(2/3)."""
        return math.pi / 4.0 * (self.volume * 3.0 / 4.0) ** (2.0 / 3.0)

    @property
    def drag_k(self) -> Array:
        """Quadratic drag coefficients ``rho A Cd / 2`` per body axis [N/(m/s)^2] (or
        ``drag_quadratic`` when given)."""
        if self.drag_quadratic is not None:
            return np.asarray(self.drag_quadratic, dtype=float)
        return 0.5 * self.water_density * self.area * np.asarray(self.drag_cd, dtype=float)





#: SITL's vehicle: the default of every function here and of ``[vehicle] hydro``
NOMINAL = HydroParams()


def mix_vectored(forward: float, lateral: float, throttle: float = 0.0, roll: float = 0.0,
                 pitch: float = 0.0, yaw: float = 0.0, fv_coupling: float = 1.0) -> Array:
    """AP_Motors6DOF::output_armed_stabilizing_vectored: motor outputs 1..6 in [-1, 1] from the
    inputs (each in [-1, 1]; throttle is the bidirectional throttle, positive up)."""
    throttle = max(-1.0, min(1.0, throttle))
    limit = max(0.0, 1.0 - fv_coupling * abs(throttle))
    out = np.zeros(6)
    for i, (r, p, y, t, f, lat) in enumerate(VECTORED_FACTORS):
        fwd = forward
        d = FORWARD_COUPLING_DIRECTION[i]
        if forward != 0.0 and d != 0 and (forward < 0) == (d < 0):
            fwd = max(-limit, min(limit, forward))
        out[i] = max(-1.0, min(1.0, roll * r + pitch * p + yaw * y + throttle * t + fwd * f + lateral * lat))
    return out


def pwm_from_outputs(out: Array | tuple[float, ...], params: HydroParams | None = None) -> tuple[int, ...]:
    """AP_Motors6DOF::calc_thrust_to_pwm: ``int16(1500 + out * 400)`` (C truncation) [us]."""
    p = params or HydroParams()
    return tuple(int(p.pwm_neutral + float(o) * p.pwm_range) for o in out)


def motor_thrust(pwm: int, params: HydroParams | None = None) -> float:
    """SIM_Submarine::calculate_forces: thrust of one thruster [N] from its PWM [us]."""
    p = params or HydroParams()
    if not (p.pwm_valid[0] < pwm < p.pwm_valid[1]) or p.deadzone[0] <= pwm <= p.deadzone[1]:
        return 0.0
    o = (pwm - p.pwm_neutral) / p.pwm_range
    return o * abs(o) * p.thrust


def motor_thrusts(pwm: tuple[int, ...] | list[int], params: HydroParams | None = None) -> Array:
    """The thrust [N] of each of the 6 thrusters, times its efficiency (no lag)."""
    p = params or HydroParams()
    return np.array([motor_thrust(int(pwm[i]), p) * p.efficiency[i] for i in range(len(VECTORED_LINEAR))])


def body_force(pwm: tuple[int, ...] | list[int], params: HydroParams | None = None,
               thrusts: Array | None = None) -> Array:
    """Sum of the thrusters' forces in the body frame (forward, right, down) [N]: of the PWMs, or of
    the thrusts [N] given (a lagged thruster's)."""
    return np.array(_thrust_force(pwm, params or HydroParams(), thrusts))


def _thrust_force(pwm: tuple[int, ...] | list[int], p: HydroParams,
                  thrusts: Array | None) -> tuple[float, float, float]:
    """:func:`body_force` in plain floats, the thrusters summed in servo order."""
    fx = fy = fz = 0.0
    for i, (lx, ly, lz) in enumerate(VECTORED_LINEAR):
        if thrusts is not None:
            t = float(thrusts[i])
        else:
            t = motor_thrust(int(pwm[i]), p)
            if p.efficiency[i] != 1.0:
                t *= p.efficiency[i]
        fx, fy, fz = fx + lx * t, fy + ly * t, fz + lz * t
    return fx, fy, fz


def rest_force(params: HydroParams | None = None) -> Array:
    """The body force [N] (forward, right, down) that holds the vehicle still below the surface:
    the net buoyancy ``weight * SIM_BUOYANCY / mass`` pushed down (SITL divides forces by
    ``weight``); 0.63 N with the defaults (the shipped model's vertical bias, 0.62 N)."""
    p = params or HydroParams()
    return np.array([0.0, 0.0, p.weight * p.buoyancy / p.mass])


def pwm_for_force(force_body: Array | tuple[float, ...],
                  params: HydroParams | None = None) -> tuple[int, ...]:
    """Motor PWMs [us] 1..6 of the vectored frame whose thrust sums to ``force_body`` [N] (forward,
    right, down): the minimum-norm thrusts of :data:`VECTORED_LINEAR`, inverted through
    SIM_Submarine's ``T = o |o| thrust`` and AP_Motors6DOF's ``int(1500 + o * 400)``, outputs
    clipped to [-1, 1]. A thrust inside the ESC deadzone gives none, as on the vehicle."""
    p = params or HydroParams()
    f = np.asarray(force_body, dtype=float)
    if f.shape != (3,) or not np.all(np.isfinite(f)):
        raise ValueError(f"force must be 3 finite components [N], got {force_body!r}")
    d = np.asarray(VECTORED_LINEAR, dtype=float)  # (6, 3): F = d^T T
    thrusts = np.linalg.pinv(d.T) @ f
    o = np.clip(np.sign(thrusts) * np.sqrt(np.abs(thrusts) / p.thrust), -1.0, 1.0)
    return pwm_from_outputs(o, p)


def rotation(yaw: float) -> Array:
    """Body (FRD, level) to NED rotation by ``yaw`` [rad]."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def drag_force(u_body: Array, params: HydroParams | None = None) -> Array:
    """SIM_Submarine::calculate_drag_force on the water-relative body velocity [m/s] -> [N]."""
    p = params or HydroParams()
    f = p.drag_k * u_body * np.abs(u_body)
    if any(p.drag_linear):
        f = f + np.asarray(p.drag_linear, dtype=float) * u_body
    return np.asarray(f)


def steady_water_velocity(force_body: Array, params: HydroParams | None = None) -> Array:
    """The body water-relative velocity [m/s] at which the drag balances ``force_body`` [N]
    (``u = sign(F) sqrt(|F| / k)`` per axis)."""
    p = params or HydroParams()
    f = np.asarray(force_body, dtype=float)
    return np.sign(f) * np.sqrt(np.abs(f) / p.drag_k)


def current_from_sitl_wind(speed: float, direction_deg: float) -> Array:
    """SIM_Aircraft::update_wind: the water velocity [m/s] NED of SIM_WIND_SPD [m/s] coming from
    SIM_WIND_DIR [deg] (SIM_WIND_DIR_Z = 0)."""
    d = math.radians(direction_deg)
    return np.array([-speed * math.cos(d), -speed * math.sin(d), 0.0])


@dataclass(frozen=True, slots=True)
class HydroState:
    """Position [m] and over-ground velocity [m/s] NED, yaw [rad], time [s]; with a thruster lag
    the present thrust [N] of each thruster (None: none yet, or no lag)."""

    position: Array
    velocity: Array
    yaw: float = 0.0
    t: float = 0.0
    thrusts: Array | None = None

    @staticmethod
    def at(position: tuple[float, ...] | Array, yaw: float = 0.0, t: float = 0.0) -> HydroState:
        p = np.zeros(3)
        q = np.asarray(position, dtype=float)
        p[: q.shape[0]] = q
        return HydroState(position=p, velocity=np.zeros(3), yaw=float(yaw), t=float(t))


def _buoyancy_accel(z: float, p: HydroParams) -> float:
    """SIM_Submarine::calculate_buoyancy_acceleration minus gravity: the net upward acceleration
    [m/s^2] at depth ``z`` [m]. Above ``height / 2`` the frame falls (``-g``); below it gravity is
    cancelled and SIM_BUOYANCY acts in proportion to ``(z - height/2) / height`` up to a half."""
    below = z - p.height / 2.0
    if below < 0.0:
        return -GRAVITY
    if below > p.height / 2.0:
        return p.buoyancy / p.mass
    return p.buoyancy * below / p.height / p.mass


def _current3(current: tuple[float, ...] | Array) -> Array:
    c = np.zeros(3)
    q = np.asarray(current, dtype=float)
    if q.shape not in ((2,), (3,)) or not np.all(np.isfinite(q)):
        raise ValueError(f"current must be 2 or 3 finite components [m/s], got {q!r}")
    c[: q.shape[0]] = q
    return c


def acceleration(state: HydroState, pwm: tuple[int, ...], current: Array, params: HydroParams) -> Array:
    """``a_ned`` [m/s^2] (module docstring); the thrust is ``state.thrusts`` when set."""
    pz = float(state.position[2])
    v = state.velocity
    c = current
    return np.array(_accel(pz, float(v[0]), float(v[1]), float(v[2]), state.yaw, pwm,
                           float(c[0]), float(c[1]), float(c[2]), params, state.thrusts))


@functools.lru_cache(maxsize=64)
def _coefficients(p: HydroParams) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...], bool]:
    """What every step of ``p`` needs, computed once per parameter set: the quadratic and linear
    drag per body axis, the mass divisor per body axis, and whether a tether acts."""
    k = tuple(float(x) for x in p.drag_k)
    lin = tuple(float(x) for x in p.drag_linear)
    div = tuple(p.weight + float(m) for m in p.added_mass) if any(p.added_mass) else ()
    return k, lin, div, bool(p.tether_pull or p.tether_drag)


def _accel(pz: float, vx: float, vy: float, vz: float, yaw: float, pwm: tuple[int, ...] | list[int],
           cx: float, cy: float, cz: float, p: HydroParams,
           thrusts: Array | None) -> tuple[float, float, float]:
    """:func:`acceleration` in plain floats (the emulator takes 400 of them a simulated second)."""
    k, lin, div, tether = _coefficients(p)
    co, si = math.cos(yaw), math.sin(yaw)
    wx, wy, wz = vx - cx, vy - cy, vz - cz
    ux, uy, uz = co * wx + si * wy, -si * wx + co * wy, wz  # rot.T @ w
    fx, fy, fz = _thrust_force(pwm, p, thrusts)
    dx, dy, dz = k[0] * ux * abs(ux), k[1] * uy * abs(uy), k[2] * uz * abs(uz)  # drag_force
    if lin[0] or lin[1] or lin[2]:
        dx, dy, dz = dx + lin[0] * ux, dy + lin[1] * uy, dz + lin[2] * uz
    fx, fy, fz = fx - dx, fy - dy, fz - dz
    if tether:
        tn = p.tether_force(np.array([wx, wy, wz]))
        fx, fy, fz = fx + (co * tn[0] + si * tn[1]), fy + (-si * tn[0] + co * tn[1]), fz + float(tn[2])
    if div:
        fx, fy, fz = fx / div[0], fy / div[1], fz / div[2]
        ax, ay, az = co * fx - si * fy, si * fx + co * fy, fz  # rot @ f
    else:
        w = p.weight
        ax, ay, az = (co * fx - si * fy) / w, (si * fx + co * fy) / w, fz / w
    return ax, ay, az - _buoyancy_accel(pz, p)


def step(state: HydroState, dt: float, pwm: tuple[int, ...] | list[int],
         current: tuple[float, ...] | Array = (0.0, 0.0, 0.0),
         params: HydroParams | None = None) -> HydroState:
    """Advance ``state`` by ``dt`` [s] with the motor PWMs [us] held, in the current [m/s] NED,
    in fixed steps of at most ``params.step`` (at most ``params.max_substeps``)."""
    p = params or HydroParams()
    if not (math.isfinite(dt) and dt >= 0.0):
        raise ValueError(f"dt must be a finite, non-negative number of seconds, got {dt}")
    if len(pwm) < 6:
        raise ValueError(f"need the PWMs of 6 motors, got {len(pwm)}")
    return _step(state, dt, tuple(int(x) for x in pwm[:6]), _current3(current), p)


def _step(state: HydroState, dt: float, pw: tuple[int, ...], c: Array, p: HydroParams) -> HydroState:
    """:func:`step` on checked inputs: six integer PWMs, a finite 3-component current."""
    n = max(1, math.ceil(dt / p.step - 1e-9)) if dt > 0.0 else 0
    if n > p.max_substeps:
        raise ValueError(f"dt {dt} s needs {n} steps of {p.step} s, more than {p.max_substeps}")
    h = dt / n if n else 0.0
    thrusts = None
    if p.thrust_lag > 0.0:
        target = motor_thrusts(pw, p)
        thrusts = np.zeros(len(target)) if state.thrusts is None else np.array(state.thrusts, dtype=float)
        gain = 1.0 - math.exp(-h / p.thrust_lag) if n else 0.0
    px, py, pz = (float(x) for x in state.position)
    vx, vy, vz = (float(x) for x in state.velocity)
    cx, cy, cz = (float(x) for x in c)
    for _ in range(n):
        if thrusts is not None:
            thrusts = thrusts + (target - thrusts) * gain
        ax, ay, az = _accel(pz, vx, vy, vz, state.yaw, pw, cx, cy, cz, p, thrusts)
        vx, vy, vz = vx + ax * h, vy + ay * h, vz + az * h
        px, py, pz = px + vx * h, py + vy * h, pz + vz * h
    return HydroState(position=np.array([px, py, pz]), velocity=np.array([vx, vy, vz]), yaw=state.yaw,
                      t=state.t + dt, thrusts=thrusts)


@dataclass(frozen=True, slots=True)
class PosVelTarget:
    """A position + velocity target as the autopilot received it: ``seq`` counts the targets
    received, ``position`` [m] and ``velocity`` [m/s] NED (2 or 3 components), ``active`` false once
    the guided timeout has passed without another one (its velocity is then zeroed)."""

    seq: int
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    active: bool = True


@dataclass
class ArduSubVehicle:
    """ArduSub GUIDED velocity loop (:mod:`sim.autopilot`) + vectored mixing + SITL physics, run at
    ArduSub's loop rate. ``update(v_target, current, dt)`` advances by ``dt`` [s] (a multiple of the
    loop period is exact) under an over-ground velocity target [m/s] NED and a current [m/s] NED."""

    state: HydroState
    hydro: HydroParams = field(default_factory=HydroParams)
    guided: GuidedParams = field(default_factory=GuidedParams)
    autopilot: GuidedVelocity = field(init=False)
    pwm: tuple[int, ...] = (1500,) * 6

    def __post_init__(self) -> None:
        self.autopilot = GuidedVelocity(self.guided)

    _posvel_seq: int | None = None

    def update(self, v_target: tuple[float, ...] | Array, current: tuple[float, ...] | Array,
               dt: float, posvel: PosVelTarget | None = None) -> HydroState:
        """``posvel``: a position + velocity target instead (:class:`PosVelTarget`; a new ``seq`` is
        a new target, handed to the autopilot at the first loop); None: the velocity target."""
        if posvel is None:
            self.autopilot.velocity_mode()
            self._posvel_seq = None
        vt = np.zeros(3)
        q = np.asarray(v_target, dtype=float)
        vt[: q.shape[0]] = q
        loop = 1.0 / self.guided.loop_rate
        n = max(1, round(dt / loop))
        if n > self.hydro.max_substeps:
            raise ValueError(f"dt {dt} s is more than {self.hydro.max_substeps} loops")
        h = dt / n
        c3 = _current3(current)
        for _ in range(n):
            s = self.state
            if posvel is not None:
                if posvel.seq != self._posvel_seq:
                    self._posvel_seq = posvel.seq
                    self.autopilot.set_posvel(posvel.position, posvel.velocity, s.position, s.velocity, h)
                if not posvel.active:
                    self.autopilot.posvel_timeout()
            fwd, lat, up = self.autopilot.update(vt, s.velocity, s.yaw, h, z=float(s.position[2]),
                                                 p_ekf=s.position)
            out = mix_vectored(fwd, lat, up, fv_coupling=self.hydro.fv_coupling)
            self.pwm = pwm_from_outputs(out, self.hydro)
            self.state = _step(s, h, self.pwm, c3, self.hydro)
        return self.state
