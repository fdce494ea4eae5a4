"""ArduSub's GUIDED over-ground velocity loop as a pure class (numpy + stdlib, no clock, no IO).

Source: ArduPilot master 90700977 (2025-05-02, the ArduSub SITL build the tests run, ``$ARDUSUB_SITL``):
``ArduSub/mode_guided.cpp`` ``ModeGuided::guided_vel_control_run``,
``libraries/AC_AttitudeControl/AC_PosControl.cpp`` ``update_NE_controller`` / ``update_U_controller``
/ ``accel_NE_mss_to_lean_angles_rad``, ``libraries/AC_PID/AC_PID_2D.cpp`` ``update_all`` /
``update_i``, ``libraries/AP_Math/control.cpp`` ``limit_accel_xy`` and ``ArduSub/motors.cpp``
``Sub::translate_pos_control_rp``.

Horizontal (per call, ``dt`` [s] is ArduSub's loop period, 1/SCHED_LOOP_RATE = 1/400 s):

* ``guided_set_velocity`` sets the desired velocity directly (no shaping) and
  ``stop_pos_NE_stabilisation`` pins the position target to the estimate, so the position P term is
  zero and the velocity target is the desired over-ground velocity ``v_d`` [m/s];
* the 2-D velocity PID ``PSC_VELXY_*`` on the EKF velocity ``v`` [m/s] (ArduSub runs it in cm/s;
  the gains are the same in m/s): error low-passed at ``FLTE`` [Hz]
  (``e += (v_d - v - e) * dt / (dt + 1 / (2 pi FLTE))``), derivative of ``e`` low-passed at
  ``FLTD`` [Hz], integrator ``I += KI e dt`` kept from growing along the previous step's limit
  vector and clipped to ``IMAX`` [cm/s^2] / 100, output ``a = KP e + I + KD de/dt + FF v_d`` [m/s^2];
  the integrator is what absorbs a steady current;
* ``limit_accel_xy``: ``|a|`` limited to ``g tan(theta_max)`` [m/s^2], cross-track first, with
  ``theta_max = min(ANGLE_MAX, althold angle)`` (AC_AttitudeControl_Sub::update_althold_lean_angle_max:
  ``acos(throttle / (0.8 * throttle_max))``, 51.3 deg at ArduSub's neutral throttle 0.5);
* ``accel_NE_mss_to_lean_angles_rad``: rotated into the body by the yaw [rad],
  ``pitch = atan(-a_fwd / g)``, ``roll = atan(a_right cos(pitch) / g)``;
* ``translate_pos_control_rp``: ``forward = -pitch / ANGLE_MAX``, ``lateral = roll / ANGLE_MAX``,
  each in [-1, 1] (ArduSub truncates the angles to integer centidegrees; kept here).

Vertical (``update_U_controller``; ``set_pos_target_U_from_climb_rate`` integrates the climb rate
into the position target): ``v_t = POSZ_P (z_t - z) + v_d,z``, ``a_t = VELZ_P (v_t - v_z)``
[cm/s^2, up positive], then the acceleration PID ``PSC_ACCZ_*`` on the measured vertical acceleration
(here the finite difference of the EKF's vertical velocity) gives the throttle
``0.001 (ACCZ_P e_a + I + ACCZ_FF a_t) + hover`` in [0, 1]; ArduSub's bidirectional throttle
``2 (throttle - 0.5)`` is the vertical demand, positive up (AP_Motors6DOF ``get_throttle_bidirectional``).
The ``PSC_ACCZ`` error filter (``FLTE`` 20 Hz) is ignored. The guided 3 s timeout belongs to the
MAVLink side, not here.

Position + velocity targets (``guided_set_destination_posvel`` / ``guided_posvel_control_run``,
type mask 3520; :meth:`GuidedVelocity.set_posvel`): the target position is advanced by the target
velocity every loop, twice (``guided_posvel_control_run`` adds ``v dt``, and
``input_pos_vel_accel_NE_cm`` adds it again to the same ``posvel_pos_target_cm.xy()`` reference),
until the next target replaces it. ``AC_PosControl::input_pos_vel_accel_NE_m`` moves the *desired*
trajectory (position, velocity, acceleration) towards that input with ``shape_pos_vel_accel_xy``
(AP_Math/control.cpp: ``sqrt_controller`` on the position error with ``KPv = jerk / (2 accel)``,
the correction speed limited to WPNAV_SPEED, then a jerk-limited acceleration), and
``update_NE_controller`` closes the position loop on it: ``v_t = sqrt_controller(p_d - p, PSC_POSXY_P,
WPNAV_ACCEL) + v_d`` (the error first clipped to the P controller's ``error_max``, 0.4 m with sub.parm,
dragging the desired position along), the velocity PID above on ``v_t`` and the desired
acceleration added as feed-forward. Entering this mode re-initialises the NE controller
(``init_NE_controller``: the desired position and velocity from the estimate, the PID's integrator
kept as the acceleration it was commanding). Vertically the target depth is the target's ``z``
(advanced by its ``vz`` the same way) held by the position P loop below, without the vertical
shaping; the limit vectors of ``update_pos_vel_accel_xy`` are not modelled.

Outputs are ArduSub's motor inputs (forward, lateral, vertical-up), each in [-1, 1]; :mod:`sim.hydro`
mixes them like ``AP_Motors6DOF::output_armed_stabilizing_vectored``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
GRAVITY = 9.80665  # [m/s^2] GRAVITY_MSS (AP_Math/definitions.h)


@dataclass(frozen=True, slots=True)
class GuidedParams:
    """ArduSub's GUIDED velocity-loop parameters; defaults are the values the SITL binary reports
    by PARAM_REQUEST_READ with ``sub.parm`` loaded (measured 2026-12-15). ``sub.parm`` sets
    PSC_VELXY_P 5.0, _I 0.5, _D 0.8, PSC_POSXY_P 2.5, PSC_VELZ_P 8, PSC_POSZ_P 3, PSC_ACCZ_P 2, _I 4,
    _FF 0.75, PSC_JERK_Z 8; the firmware's own Sub defaults (AC_PosControl.cpp, APM_BUILD_ArduSub)
    are VELXY_P 1.0, _I 0.5, _D 0.0, IMAX 1000, FLTE/FLTD 5.

    Used by position + velocity targets only (velocity targets: ``stop_pos_NE_stabilisation`` pins
    the position target and ``guided_set_velocity`` sets the desired velocity without shaping):
    PSC_POSXY_P 2.5, PSC_JERK_XY 5 m/s^3, WPNAV_ACCEL 250 cm/s^2 and WPNAV_SPEED 100 cm/s (the NE
    limits ``wp_and_spline_init_cm`` sets on entering GUIDED). Read but not used: PILOT_SPEED_UP
    200 cm/s, PILOT_SPEED_DN 0 and PILOT_ACCEL_Z 200 cm/s^2 (the vertical limits of
    ``guided_vel_control_start``), PSC_VELZ_I 0, PSC_ACCZ_D 0, MOT_PWM_MIN/MAX 1100/1900,
    MOT_FV_CPLNG_K 1 (:mod:`sim.hydro`), FRAME_CONFIG 1 (vectored)."""

    vel_xy_p: float = 5.0  # PSC_VELXY_P [(m/s^2)/(m/s)]
    vel_xy_i: float = 0.5  # PSC_VELXY_I [(m/s^2)/m]
    vel_xy_d: float = 0.8  # PSC_VELXY_D [(m/s^2)/(m/s^2)]
    vel_xy_ff: float = 0.0  # PSC_VELXY_FF
    vel_xy_imax: float = 1000.0  # PSC_VELXY_IMAX [cm/s^2]
    vel_xy_filt_e: float = 5.0  # PSC_VELXY_FLTE [Hz]
    vel_xy_filt_d: float = 5.0  # PSC_VELXY_FLTD [Hz]
    angle_max: float = 4500.0  # ANGLE_MAX [cdeg]
    psc_angle_max: float = 0.0  # PSC_ANGLE_MAX [deg] (0: use ANGLE_MAX)
    pos_z_p: float = 3.0  # PSC_POSZ_P [1/s]
    vel_z_p: float = 8.0  # PSC_VELZ_P [1/s]
    acc_z_p: float = 2.0  # PSC_ACCZ_P [per-mille throttle / (cm/s^2)]
    acc_z_i: float = 4.0  # PSC_ACCZ_I
    acc_z_ff: float = 0.75  # PSC_ACCZ_FF
    acc_z_imax: float = 500.0  # PSC_ACCZ_IMAX 100, raised to hover * 1000 by update_U_controller
    throttle_hover: float = 0.5  # ArduSub's neutral throttle [0..1] (MOT_THST_HOVER role)
    loop_rate: float = 400.0  # SCHED_LOOP_RATE [Hz]
    pos_xy_p: float = 2.5  # PSC_POSXY_P [1/s] (firmware default for ArduSub 1.0)
    wp_speed: float = 100.0  # WPNAV_SPEED [cm/s]: NE shaping speed and position-correction limit
    wp_accel: float = 250.0  # WPNAV_ACCEL [cm/s^2]: NE shaping acceleration and correction limit
    jerk_xy: float = 5.0  # PSC_JERK_XY [m/s^3]

    def accel_max(self, throttle: float = 0.5) -> float:
        """``g tan(theta_max)`` [m/s^2]: ANGLE_MAX / PSC_ANGLE_MAX and the althold lean angle."""
        lean = math.radians(self.psc_angle_max) if self.psc_angle_max > 0.0 \
            else math.radians(self.angle_max / 100.0)
        althold = math.acos(min(1.0, max(0.0, throttle / 0.8)))
        return GRAVITY * math.tan(min(lean, max(althold, math.radians(10.0))))


def _alpha(dt: float, hz: float) -> float:
    """AC_PID ``calc_lowpass_alpha_dt``: ``dt / (dt + 1 / (2 pi hz))`` (1 when hz <= 0)."""
    if hz <= 0.0:
        return 1.0
    return dt / (dt + 1.0 / (2.0 * math.pi * hz))


def sqrt_controller(error: float, p: float, second_ord_lim: float, dt: float) -> float:
    """AP_Math/control.cpp ``sqrt_controller``: linear ``p error`` near zero, ``sqrt(2 lim (|e| -
    lim / (2 p^2)))`` beyond ``lim / p^2``; with ``dt > 0`` clamped so as not to overshoot in one step."""
    if second_ord_lim <= 0.0:
        rate = error * p
    elif p == 0.0:
        rate = math.copysign(math.sqrt(2.0 * second_ord_lim * abs(error)), error) if error else 0.0
    else:
        linear = second_ord_lim / (p * p)
        if error > linear:
            rate = math.sqrt(2.0 * second_ord_lim * (error - linear / 2.0))
        elif error < -linear:
            rate = -math.sqrt(2.0 * second_ord_lim * (-error - linear / 2.0))
        else:
            rate = error * p
    if dt > 0.0:
        return max(-abs(error) / dt, min(abs(error) / dt, rate))
    return rate


def sqrt_controller_xy(error: Array, p: float, second_ord_lim: float, dt: float) -> Array:
    """The vector ``sqrt_controller``: along the error, its length shaped."""
    n = float(np.linalg.norm(error))
    if n <= 0.0:
        return np.zeros(2)
    return error * (sqrt_controller(n, p, second_ord_lim, dt) / n)


def inv_sqrt_controller(output: float, p: float, d_max: float) -> float:
    """AP_Math/control.cpp ``inv_sqrt_controller``: the error whose ``sqrt_controller`` is ``output``."""
    if d_max > 0.0 and p == 0.0:
        return output * output / (2.0 * d_max)
    if d_max <= 0.0:
        return output / p if p != 0.0 else 0.0
    if abs(output) < d_max / p:
        return output / p
    stop = d_max / (p * p) * 0.5 + output * output / (2.0 * d_max)
    return stop if output > 0.0 else -stop


def _limit_length(v: Array, n_max: float) -> Array:
    n = float(np.linalg.norm(v))
    return v * (n_max / n) if n > n_max > 0.0 else v


CORNER_ACCELERATION_RATIO = 1.0 / math.sqrt(2.0)  # AP_Math/control.h


def shape_pos_vel_accel_xy(pos_in: Array, vel_in: Array, pos: Array, vel: Array, accel: Array,
                           vel_max: float, accel_max: float, jerk_max: float, dt: float) -> Array:
    """AP_Math/control.cpp ``shape_pos_vel_accel_xy`` + ``shape_vel_accel_xy`` + ``shape_accel_xy``
    (no input acceleration, ``limit_total`` false): the new acceleration of the trajectory at
    (``pos``, ``vel``, ``accel``) that closes on the input (``pos_in``, ``vel_in``) [m, m/s, m/s^2]."""
    kpv = 0.5 * jerk_max / accel_max
    vel_t = _limit_length(sqrt_controller_xy(pos_in - pos, kpv, 0.5 * accel_max, dt), vel_max) + vel_in
    kpa = jerk_max / accel_max
    acc_t = sqrt_controller_xy(vel_t - vel, kpa, jerk_max, dt)
    n_in = float(np.linalg.norm(vel_t))
    if n_in == 0.0:
        acc_t = _limit_length(acc_t, accel_max)
    else:
        u = vel_t / n_in
        along = float(u @ acc_t)
        cross = acc_t - u * along
        if along * along <= float(cross @ cross):
            acc_t = _limit_length(acc_t, accel_max)
        else:
            cross = _limit_length(cross, CORNER_ACCELERATION_RATIO * accel_max)
            lim = math.sqrt(max(0.0, accel_max * accel_max - float(cross @ cross)))
            acc_t = cross + u * max(-lim, min(lim, along))
    return accel + _limit_length(acc_t - accel, jerk_max * dt)


def limit_accel_xy(vel: Array, accel: Array, accel_max: float) -> tuple[Array, bool]:
    """AP_Math/control.cpp ``limit_accel_xy``: ``accel`` [m/s^2] limited to ``accel_max``,
    keeping the component across ``vel`` first. Returns (accel, limited)."""
    ax, ay, limited = _limit_accel(float(vel[0]), float(vel[1]), float(accel[0]), float(accel[1]), accel_max)
    return (np.array([ax, ay]) if limited else accel), limited


def _limit_accel(vx: float, vy: float, ax: float, ay: float, accel_max: float) -> tuple[float, float, bool]:
    """:func:`limit_accel_xy` in plain floats: (a_x, a_y, limited)."""
    if accel_max <= 0.0 or ax * ax + ay * ay <= accel_max * accel_max:
        return ax, ay, False
    n = math.sqrt(vx * vx + vy * vy)
    if n == 0.0:
        f = accel_max / math.sqrt(ax * ax + ay * ay)
        return ax * f, ay * f, True
    ux, uy = vx / n, vy / n
    along = ux * ax + uy * ay
    cx, cy = ax - ux * along, ay - uy * along
    c = math.sqrt(cx * cx + cy * cy)
    if c > accel_max:
        return cx * (accel_max / c), cy * (accel_max / c), True
    lim = math.sqrt(max(0.0, accel_max * accel_max - c * c))
    along = min(lim, max(-lim, along))
    return cx + ux * along, cy + uy * along, True


class GuidedVelocity:
    """ArduSub GUIDED velocity controller (module docstring). ``update`` returns the motor inputs
    (forward, lateral, vertical-up), each in [-1, 1]."""

    def __init__(self, params: GuidedParams | None = None) -> None:
        self.p = params or GuidedParams()
        self.reset()

    def reset(self) -> None:
        """``init_NE_controller`` / ``init_U_controller`` from a level attitude: all state zero."""
        self.error = np.zeros(2)  # filtered velocity error [m/s]
        self.derivative = np.zeros(2)  # [m/s^2]
        self.integrator = np.zeros(2)  # [m/s^2]
        self.limit = np.zeros(2)  # previous unbounded accel when it was limited [m/s^2]
        self.accel_target = np.zeros(2)  # [m/s^2] NE, after limiting
        self.z_target: float | None = None  # [m, down]
        self.vz_last: float | None = None  # [m/s, down]
        self.acc_z_integrator = 0.0  # [per-mille throttle]
        self.throttle = self.p.throttle_hover
        self._fresh = True
        self.posvel: tuple[Array, Array] | None = None  # the position + velocity input [m, m/s] NE(D)
        self.desired: tuple[Array, Array, Array] | None = None  # NE p_d, v_d, a_d of the shaping

    def set_posvel(self, p_ned: tuple[float, ...] | Array, v_ned: tuple[float, ...] | Array,
                   p_ekf: tuple[float, ...] | Array, v_ekf: tuple[float, ...] | Array, dt: float) -> None:
        """A position + velocity target arrives (``guided_set_destination_posvel``): [m] and [m/s] NED
        (2 or 3 components), the EKF's position and velocity now, ``dt`` the loop period [s]. The
        first one after velocity targets (or a reset) re-initialises the NE controller."""
        pt, vt = np.array(p_ned, dtype=float), np.array(v_ned, dtype=float)
        if pt.shape not in ((2,), (3,)) or vt.shape != pt.shape or not (
                np.all(np.isfinite(pt)) and np.all(np.isfinite(vt))):
            raise ValueError(f"a position + velocity target needs 2 or 3 matching finite components, "
                             f"got {pt}, {vt}")
        if self.desired is None:  # guided_posvel_control_start -> init_NE_controller
            pe, ve = np.asarray(p_ekf, dtype=float)[:2], np.asarray(v_ekf, dtype=float)[:2]
            self.desired = (pe.copy(), ve.copy(), np.zeros(2))
            self._fresh = True  # reset_filter; the integrator keeps the acceleration commanded
            self.integrator = self.accel_target - ve * self.p.vel_xy_ff
            if pt.shape == (3,):
                self.z_target = float(pt[2])
        self.posvel = (pt, vt)
        self._input_ne(dt)

    def posvel_timeout(self) -> None:
        """No target for GUIDED_POSVEL_TIMEOUT_MS: the target velocity becomes zero, the target
        position stays where it has got to (the vehicle holds it)."""
        if self.posvel is not None:
            self.posvel = (self.posvel[0], np.zeros_like(self.posvel[1]))

    def velocity_mode(self) -> None:
        """A velocity target arrives: leave position + velocity (``guided_vel_control_start``)."""
        if self.desired is not None:
            self.posvel, self.desired = None, None

    def _input_ne(self, dt: float) -> None:
        """``input_pos_vel_accel_NE_m``: the desired trajectory advanced and shaped towards the
        input, the input advanced by its velocity."""
        assert self.posvel is not None and self.desired is not None
        p = self.p
        pt, vt = self.posvel
        pd, vd, ad = self.desired
        pd = pd + vd * dt + ad * (0.5 * dt * dt)
        vd = vd + ad * dt
        ad = shape_pos_vel_accel_xy(pt[:2], vt[:2], pd, vd, ad, p.wp_speed / 100.0, p.wp_accel / 100.0,
                                    p.jerk_xy, dt)
        self.desired = (pd, vd, ad)
        adv = pt.copy()
        adv[:2] = pt[:2] + vt[:2] * dt
        self.posvel = (adv, vt)

    def _posvel_targets(self, p_ekf: Array, dt: float) -> tuple[Array, Array, Array]:
        """One loop of ``guided_posvel_control_run`` + ``update_NE_controller``'s position P:
        (the NE velocity target, the desired acceleration feed-forward, the desired velocity)."""
        assert self.posvel is not None and self.desired is not None
        p = self.p
        pt, vt = self.posvel
        adv = pt + vt * dt  # guided_posvel_control_run advances it ...
        if adv.shape == (3,):
            self.z_target = float(adv[2])
        self.posvel = (adv, vt)
        self._input_ne(dt)  # ... and input_pos_vel_accel_NE_cm again
        pd, vd, ad = self.desired
        speed, accel = p.wp_speed / 100.0, p.wp_accel / 100.0
        err = pd - p_ekf[:2]
        emax = inv_sqrt_controller(speed, p.pos_xy_p, accel)
        n = float(np.linalg.norm(err))
        if emax > 0.0 and n > emax:  # AC_P_2D::update_all: the target is dragged along
            err = err * (emax / n)
            pd = p_ekf[:2] + err
            self.desired = (pd, vd, ad)
        return sqrt_controller_xy(err, p.pos_xy_p, accel, 0.0) + vd, ad, vd

    def update(self, v_target_ned: tuple[float, ...] | Array, v_ekf_ned: tuple[float, ...] | Array,
               yaw: float, dt: float, z: float | None = None,
               p_ekf: tuple[float, ...] | Array | None = None) -> tuple[float, float, float]:
        """One loop of ``dt`` [s]: over-ground target and EKF velocity [m/s] NED (2 or 3 components),
        yaw [rad], optional depth ``z`` [m, down] for the vertical position hold. After
        :meth:`set_posvel` (until :meth:`velocity_mode`) the position + velocity target is flown
        instead of ``v_target_ned``, on the EKF position ``p_ekf`` [m] NED (required then).
        Returns (forward, lateral, vertical-up) in [-1, 1]."""
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt}")
        vt = [float(x) for x in v_target_ned]
        ve = [float(x) for x in v_ekf_ned]
        if len(vt) not in (2, 3) or len(ve) != len(vt):
            raise ValueError(f"targets and velocity need 2 or 3 matching components, "
                             f"got {(len(vt),)}, {(len(ve),)}")
        if not (all(map(math.isfinite, vt)) and all(map(math.isfinite, ve)) and math.isfinite(yaw)):
            raise ValueError("inputs must be finite")
        p = self.p
        ffx = ffy = 0.0
        lvx, lvy = vt[0], vt[1]  # the velocity limit_accel_xy keeps the cross-track share across
        if self.posvel is not None:
            if p_ekf is None:
                raise ValueError("a position + velocity target needs the EKF position")
            pv = self.posvel[1]
            ne, acc_ff, v_limit = self._posvel_targets(np.asarray(p_ekf, dtype=float), dt)
            ffx, ffy, lvx, lvy = float(acc_ff[0]), float(acc_ff[1]), float(v_limit[0]), float(v_limit[1])
            vt[0], vt[1] = float(ne[0]), float(ne[1])
            if len(vt) == 3 and pv.shape == (3,):
                vt[2] = float(pv[2])
        # --- AC_PID_2D::update_all on the NE velocity (in plain floats: 400 calls a second)
        rx, ry = vt[0] - ve[0], vt[1] - ve[1]
        if self._fresh:
            ex, ey, dx, dy = rx, ry, 0.0, 0.0
        else:
            lx, ly = float(self.error[0]), float(self.error[1])
            ae, ad = _alpha(dt, p.vel_xy_filt_e), _alpha(dt, p.vel_xy_filt_d)
            ex, ey = lx + (rx - lx) * ae, ly + (ry - ly) * ae
            dx, dy = float(self.derivative[0]), float(self.derivative[1])
            dx, dy = dx + ((ex - lx) / dt - dx) * ad, dy + ((ey - ly) / dt - dy) * ad
        self.error, self.derivative = np.array([ex, ey]), np.array([dx, dy])
        gx, gy = ex * p.vel_xy_i * dt, ey * p.vel_xy_i * dt  # AC_PID_2D::update_i
        ix, iy = float(self.integrator[0]), float(self.integrator[1])
        before = math.sqrt(ix * ix + iy * iy)
        ix, iy = ix + gx, iy + gy
        if gx * float(self.limit[0]) + gy * float(self.limit[1]) > 0.0:
            n = math.sqrt(ix * ix + iy * iy)
            if n > before:
                ix, iy = ix * (before / n), iy * (before / n)
        imax = p.vel_xy_imax / 100.0
        n = math.sqrt(ix * ix + iy * iy)
        if n > imax:
            ix, iy = ix * (imax / n), iy * (imax / n)
        self.integrator = np.array([ix, iy])
        ax = (ex * p.vel_xy_p + ix + dx * p.vel_xy_d + vt[0] * p.vel_xy_ff) + ffx
        ay = (ey * p.vel_xy_p + iy + dy * p.vel_xy_d + vt[1] * p.vel_xy_ff) + ffy
        # --- limit_accel_xy with the lean-angle limit
        lax, lay, limited = _limit_accel(lvx, lvy, ax, ay, p.accel_max(self.throttle))
        self.limit = np.array([ax, ay] if limited else [0.0, 0.0])
        self.accel_target = np.array([lax, lay])
        # --- accel_NE_mss_to_lean_angles_rad and translate_pos_control_rp
        cy, sy = math.cos(yaw), math.sin(yaw)
        a_fwd = lax * cy + lay * sy
        a_right = -lax * sy + lay * cy
        pitch = math.atan(-a_fwd / GRAVITY)
        roll = math.atan(a_right * math.cos(pitch) / GRAVITY)
        amax_cd = p.angle_max
        fwd_cd = max(-amax_cd, min(amax_cd, float(int(-math.degrees(pitch) * 100.0))))
        lat_cd = max(-amax_cd, min(amax_cd, float(int(math.degrees(roll) * 100.0))))
        vertical = self._vertical(vt, ve, dt, z) if len(vt) == 3 else 0.0
        self._fresh = False
        return fwd_cd / amax_cd, lat_cd / amax_cd, vertical

    def _vertical(self, vt: Sequence[float], ve: Sequence[float], dt: float, z: float | None) -> float:
        """update_U_controller (module docstring); up positive, returns 2 (throttle - 0.5)."""
        p = self.p
        vz_d_up, vz_up = -float(vt[2]), -float(ve[2])
        if z is not None:
            if self.z_target is None:
                self.z_target = float(z)
            if self.posvel is None or self.posvel[0].shape != (3,):  # else the target's z
                self.z_target -= vz_d_up * dt  # set_pos_target_U_from_climb_rate (z is down)
            v_t = p.pos_z_p * (float(z) - self.z_target) + vz_d_up  # up positive: target above -> up
        else:
            v_t = vz_d_up
        a_t = p.vel_z_p * (v_t - vz_up) * 100.0  # [cm/s^2], PSC_VELZ_I = 0 (SITL)
        a_meas = 0.0 if self.vz_last is None else (vz_up - self.vz_last) / dt * 100.0
        self.vz_last = vz_up
        e = a_t - a_meas
        i = self.acc_z_integrator + e * p.acc_z_i * dt
        self.acc_z_integrator = max(-p.acc_z_imax, min(p.acc_z_imax, i))
        thr = 0.001 * (p.acc_z_p * e + self.acc_z_integrator + p.acc_z_ff * a_t) + p.throttle_hover
        self.throttle = max(0.0, min(1.0, thr))
        return 2.0 * (self.throttle - 0.5)
