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

Outputs are ArduSub's motor inputs (forward, lateral, vertical-up), each in [-1, 1]; :mod:`sim.hydro`
mixes them like ``AP_Motors6DOF::output_armed_stabilizing_vectored``.
"""

from __future__ import annotations

import math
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

    Read but not used by this path: PSC_POSXY_P 2.5 (``stop_pos_NE_stabilisation`` pins the position
    target), PSC_JERK_XY 5 m/s^3, WPNAV_ACCEL 250 cm/s^2 and WPNAV_SPEED 100 cm/s (``guided_set_velocity``
    sets the desired velocity without shaping), PILOT_SPEED_UP 200 cm/s, PILOT_SPEED_DN 0 and
    PILOT_ACCEL_Z 200 cm/s^2 (the vertical limits of ``guided_vel_control_start``), PSC_VELZ_I 0,
    PSC_ACCZ_D 0, MOT_PWM_MIN/MAX 1100/1900, MOT_FV_CPLNG_K 1 (:mod:`sim.hydro`), FRAME_CONFIG 1
    (vectored)."""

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


def limit_accel_xy(vel: Array, accel: Array, accel_max: float) -> tuple[Array, bool]:
    """AP_Math/control.cpp ``limit_accel_xy``: ``accel`` [m/s^2] limited to ``accel_max``,
    keeping the component across ``vel`` first. Returns (accel, limited)."""
    if accel_max <= 0.0 or float(accel @ accel) <= accel_max * accel_max:
        return accel, False
    n = float(np.linalg.norm(vel))
    if n == 0.0:
        return accel * (accel_max / float(np.linalg.norm(accel))), True
    u = vel / n
    along = float(u @ accel)
    cross = accel - u * along
    c = float(np.linalg.norm(cross))
    if c > accel_max:
        return cross * (accel_max / c), True
    lim = math.sqrt(max(0.0, accel_max * accel_max - c * c))
    return cross + u * min(lim, max(-lim, along)), True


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

    def update(self, v_target_ned: tuple[float, ...] | Array, v_ekf_ned: tuple[float, ...] | Array,
               yaw: float, dt: float, z: float | None = None) -> tuple[float, float, float]:
        """One loop of ``dt`` [s]: over-ground target and EKF velocity [m/s] NED (2 or 3 components),
        yaw [rad], optional depth ``z`` [m, down] for the vertical position hold.
        Returns (forward, lateral, vertical-up) in [-1, 1]."""
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt}")
        vt = np.asarray(v_target_ned, dtype=float)
        ve = np.asarray(v_ekf_ned, dtype=float)
        if vt.shape not in ((2,), (3,)) or ve.shape != vt.shape:
            raise ValueError(f"targets and velocity need 2 or 3 matching components, "
                             f"got {vt.shape}, {ve.shape}")
        if not (np.all(np.isfinite(vt)) and np.all(np.isfinite(ve)) and math.isfinite(yaw)):
            raise ValueError("inputs must be finite")
        p = self.p
        # --- AC_PID_2D::update_all on the NE velocity
        raw = vt[:2] - ve[:2]
        if self._fresh:
            self.error = raw.copy()
            self.derivative = np.zeros(2)
        else:
            last = self.error.copy()
            self.error = self.error + (raw - self.error) * _alpha(dt, p.vel_xy_filt_e)
            self.derivative = self.derivative + ((self.error - last) / dt - self.derivative) \
                * _alpha(dt, p.vel_xy_filt_d)
        delta = self.error * p.vel_xy_i * dt  # AC_PID_2D::update_i
        before = float(np.linalg.norm(self.integrator))
        self.integrator = self.integrator + delta
        if float(delta @ self.limit) > 0.0:
            n = float(np.linalg.norm(self.integrator))
            if n > before:
                self.integrator *= before / n
        imax = p.vel_xy_imax / 100.0
        n = float(np.linalg.norm(self.integrator))
        if n > imax:
            self.integrator *= imax / n
        accel = (self.error * p.vel_xy_p + self.integrator + self.derivative * p.vel_xy_d
                 + vt[:2] * p.vel_xy_ff)
        # --- limit_accel_xy with the lean-angle limit
        limited_accel, limited = limit_accel_xy(vt[:2], accel, p.accel_max(self.throttle))
        self.limit = accel.copy() if limited else np.zeros(2)
        self.accel_target = limited_accel
        # --- accel_NE_mss_to_lean_angles_rad and translate_pos_control_rp
        cy, sy = math.cos(yaw), math.sin(yaw)
        a_fwd = limited_accel[0] * cy + limited_accel[1] * sy
        a_right = -limited_accel[0] * sy + limited_accel[1] * cy
        pitch = math.atan(-a_fwd / GRAVITY)
        roll = math.atan(a_right * math.cos(pitch) / GRAVITY)
        amax_cd = p.angle_max
        fwd_cd = max(-amax_cd, min(amax_cd, float(int(-math.degrees(pitch) * 100.0))))
        lat_cd = max(-amax_cd, min(amax_cd, float(int(math.degrees(roll) * 100.0))))
        vertical = self._vertical(vt, ve, dt, z) if vt.shape == (3,) else 0.0
        self._fresh = False
        return fwd_cd / amax_cd, lat_cd / amax_cd, vertical

    def _vertical(self, vt: Array, ve: Array, dt: float, z: float | None) -> float:
        """update_U_controller (module docstring); up positive, returns 2 (throttle - 0.5)."""
        p = self.p
        vz_d_up, vz_up = -float(vt[2]), -float(ve[2])
        if z is not None:
            if self.z_target is None:
                self.z_target = float(z)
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
