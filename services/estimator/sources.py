"""Where the estimator's through-water velocity comes from (pure: numpy + stdlib, no clock, no IO).

The current filter (:mod:`services.estimator.filter`) measures ``c = v_ground - v_water``; ``v_water``
comes from ``dvl``, ``thrust_model`` (:mod:`services.estimator.thrust_model`), ``command`` or ``none``.
The sources, their order of preference and their variances: docs/velocity-semantics.md,
"The estimator's sources".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from protocol.messages import (
    DEFAULT_VELOCITY_SEMANTICS,
    VELOCITY_SEMANTICS,
    EstimateSource,
    VelocitySemantics,
)
from services.estimator import thrust_model as tm
from services.estimator.drag_fit import DragFit, DragFitError

Array = NDArray[np.float64]



class SourceError(ValueError):
    """A parameter or input the source selection cannot use."""


class Measurement(NamedTuple):
    """The through-water velocity of one sample: ``source``; ``velocity`` NED [m/s] and its
    covariance [m^2/s^2] (``dvl`` and ``thrust_model``), or ``commanded`` [m/s] for the filter's
    command model (``command``); all None for ``none``."""

    source: EstimateSource
    velocity: Array | None = None
    covariance: Array | None = None
    commanded: Array | None = None
    #: [m^2/s^2] the thrust model's systematic error at this sample (``thrust_model`` only): a bias
    #: that averaging does not remove, added to the estimate's reported covariance, not fused
    systematic: Array | None = None


def _nonneg(name: str, x: float) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0:
        raise SourceError(f"{name} must be a finite number >= 0, got {x!r}")
    return float(x)


@dataclass(frozen=True, slots=True)
class SourceConfig:
    """``semantics``: what the vehicle's setpoint is (:class:`VelocitySemantics`); ``model``: the thrust
    model; ``dvl_sigma``, ``thrust_sigma`` [m/s]: 1-sigma per axis of the DVL and of the steady
    thrust model; ``mass`` [kg]: the force per unit acceleration in the thrust model's balance
    (SITL divides forces by its ``weight``, 10.5 kg; 0 turns the correction off);
    ``accel_share``: the fraction of the acceleration correction taken as its 1-sigma error;
    ``force_rel_sigma`` and ``force_sigma`` [N]: the 1-sigma systematic error of the thrust model's
    force balance, ``force_rel_sigma |F| + force_sigma`` per body axis (a vehicle whose drag,
    thrusters or tether differ from the model's; docs/currents.md measured 0.2 and the model's
    calibration residual ``fit_rms``), see :func:`systematic_covariance`; ``thruster_rel_sigma``: each
    thruster's thrust trusted to this fraction (1-sigma), counted on every axis it pushes along (a
    thruster weaker than the others shows across the axes even where their forces cancel; 0.05
    measured). All three 0 (this core's default): no systematic term, the reported sigma is the
    filter's; the estimator service's defaults are the measured values (docs/currents.md)."""

    semantics: VelocitySemantics = DEFAULT_VELOCITY_SEMANTICS
    model: tm.VehicleModel = field(default_factory=tm.VehicleModel)
    dvl_sigma: float = 0.02
    thrust_sigma: float = 0.02
    mass: float = 10.5
    accel_share: float = 0.5
    force_rel_sigma: float = 0.0
    force_sigma: float = 0.0
    thruster_rel_sigma: float = 0.0

    def __post_init__(self) -> None:
        if self.semantics not in VELOCITY_SEMANTICS:
            raise SourceError(f"semantics must be one of {', '.join(VELOCITY_SEMANTICS)}, "
                              f"got {self.semantics!r}")
        object.__setattr__(self, "semantics", VelocitySemantics(self.semantics))
        for name in ("dvl_sigma", "thrust_sigma", "mass", "accel_share", "force_rel_sigma",
                     "thruster_rel_sigma", "force_sigma"):
            _nonneg(name, getattr(self, name))

    @property
    def systematic(self) -> bool:
        """The thrust model's systematic error is reported (any of its three parameters > 0)."""
        return self.force_rel_sigma > 0.0 or self.force_sigma > 0.0 or self.thruster_rel_sigma > 0.0


def systematic_covariance(force: Array, u: Array, k: Array, rel: Array | float, floor: float,
                          extra: Array | float = 0.0) -> Array:
    """Body-frame diagonal [m^2/s^2] of the thrust model's systematic velocity error.

    The force balance ``F = k u|u|`` is trusted to ``dF = rel |F| + floor`` [N] (1-sigma) per body
    axis: a drag ``x`` off (0.3 for 30 %) errs by about ``x / 2`` of the speed, inside 2 sigma for
    ``rel >= x`` near ``x`` 0.2 (exactly: ``1/sqrt(1 - x) - 1`` for less drag); a tether's pull or a
    thruster's loss is a force the model does not know. Through ``u = sqrt(F / k)`` that is
    ``du = min(dF / (2 k |u|), sqrt(dF / k))`` [m/s] (the slope, bounded by the error at rest).
    Unlike the thrust model's noise it does not average down over samples: the estimator adds it to
    the reported covariance. ``extra`` [N]: more force error per axis (the thrusters' own, from
    ``thruster_rel_sigma``). ``rel`` may differ per axis (the drag fit's own, where it is in use)."""
    df = rel * np.abs(force) + floor + extra
    du = np.minimum(df / (2.0 * k * np.maximum(np.abs(u), 1e-9)), np.sqrt(df / k))
    return np.asarray(du * du)


def deadzone_speed(model: tm.VehicleModel) -> Array:
    """Per body axis [m/s]: the water speed whose drag balances the thrust at the deadzone's edge
    of every thruster pushing along that axis."""
    t = model.thrust
    edge = max(abs(t.deadzone[1] - t.neutral), abs(t.neutral - t.deadzone[0])) / t.range
    force = edge * edge * t.max * np.abs(model.frame.directions).sum(axis=0)
    return np.asarray(np.sqrt(force / np.asarray(model.drag)))


class SourceSelector:
    """Picks each NavState's through-water velocity (module docstring). Keeps the previous
    over-ground velocity for the acceleration; :meth:`reset` forgets it. ``fit``: the drag refined
    from the water track (:mod:`services.estimator.drag_fit`), fed and used here; None: off."""

    def __init__(self, cfg: SourceConfig | None = None, fit: DragFit | None = None) -> None:
        self.cfg = cfg or SourceConfig()
        self._dz = deadzone_speed(self.cfg.model)
        self._k = np.asarray(self.cfg.model.drag, dtype=float)
        # the thrust model's constants as floats: its balance runs on every sample (plain floats:
        # numpy on 3-vectors costs more than the arithmetic, docs/performance.md "Onboard CPU")
        model = self.cfg.model
        self._dirs = tuple(tuple(float(x) for x in d) for d in model.frame.directions)
        self._absdirs = tuple(tuple(abs(x) for x in d) for d in self._dirs)
        self._kf = tuple(float(x) for x in model.drag)
        self._biasf = tuple(float(x) for x in model.bias)
        self._dz2 = tuple(float(x) ** 2 / 3.0 for x in self._dz)
        self.fit = fit  # its refused samples counted, the last reason kept
        self.fit_refused = 0
        self.fit_error: str | None = None
        self.reset()

    def reset(self) -> None:
        self._last: tuple[float, Array] | None = None  # (time [s], over-ground velocity NED [m/s])

    def _accel(self, now: float, v_g: Array) -> Array:
        """Finite difference of the over-ground velocity [m/s^2] NED since the previous sample
        (zero for the first, after a gap of more than 1 s, or for a repeated stamp)."""
        prev, self._last = self._last, (now, v_g.copy())
        if prev is None or prev[1].shape != v_g.shape:
            return np.zeros_like(v_g)
        dt = now - prev[0]
        if not 0.0 < dt <= 1.0:
            return np.zeros_like(v_g)
        return (v_g - prev[1]) / dt

    def select(self, now: float, velocity: Sequence[float], *, attitude: Sequence[float] = (0.0, 0.0, 0.0),
               motor_pwm: Sequence[int] | None = None, dvl_water_velocity: Sequence[float] | None = None,
               water_velocity: Sequence[float] | None = None, commanded: Sequence[float] | None = None,
               armed: bool = True) -> Measurement:
        """The measurement of one navigation sample at ``now`` [s]: ``velocity`` over ground
        [m/s] NED (2 or 3), the attitude (roll, pitch, yaw) [rad] and what the vehicle reports.
        Raises :class:`SourceError` for a non-finite or wrongly sized input (state unchanged)."""
        v_g = _vec("velocity", velocity, None)
        n = v_g.shape[0]
        att = _vec("attitude", attitude, 3)
        if not (isinstance(now, (int, float)) and not isinstance(now, bool) and math.isfinite(now)):
            raise SourceError(f"now must be a finite time [s], got {now!r}")
        dvl = _vec("dvl_water_velocity", dvl_water_velocity, n) if dvl_water_velocity is not None else None
        rep = _vec("water_velocity", water_velocity, n) if water_velocity is not None else None
        cmd = _vec("commanded", commanded, n) if commanded is not None else None
        pwm = None
        if motor_pwm is not None:
            need = len(self.cfg.model.frame.factors)
            if len(motor_pwm) < need:
                raise SourceError(f"motor_pwm needs {need} PWMs for frame {self.cfg.model.frame.name}, "
                                  f"got {len(motor_pwm)}")
            pwm = [float(p) for p in motor_pwm[:need]]
            if not all(math.isfinite(p) for p in pwm):
                raise SourceError("motor_pwm must be finite")
        a = self._accel(float(now), v_g)
        c = self.cfg
        if dvl is not None or rep is not None:
            v = dvl if dvl is not None else rep
            assert v is not None
            if self.fit is not None and pwm is not None:
                self._feed(float(now), pwm, att, a, v)
            return Measurement(EstimateSource.DVL, v, c.dvl_sigma ** 2 * np.eye(n))
        if c.semantics == VelocitySemantics.WATER_RELATIVE:
            # the vehicle's own loop tracks the command through the water: the command, through
            # the vehicle's response, is the better measurement; the thrust model is a fallback
            if cmd is None and not armed:
                cmd = np.zeros(n)  # disarmed: no thrust, the vehicle drifts with the water
            if cmd is not None:
                return Measurement(EstimateSource.COMMAND, commanded=cmd)
        if pwm is not None:
            v, cov, sys_cov = self._thrust(pwm, att, a)
            return Measurement(EstimateSource.THRUST_MODEL, v[:n].copy(), cov[:n, :n].copy(),
                               systematic=sys_cov[:n, :n].copy() if c.systematic else None)
        return Measurement(EstimateSource.NONE)

    def _balance(self, pwm: list[float], att: Array, a_ned: Array) -> tuple[Array, Array, Array, Array]:
        """Body -> NED rotation, body acceleration [m/s^2], the drag's force ``F_thrust - bias - mass a``
        [N] and, per body axis, whether a thruster pushing along it sits inside its deadzone."""
        rot, a_body, f, pushes = self._balance_f(pwm, att, a_ned)
        return np.array(rot), np.array(a_body), np.array(f), np.array(pushes)

    def _balance_f(self, pwm: list[float], att: Array, a_ned: Array
                   ) -> tuple[tuple[tuple[float, float, float], ...], list[float], list[float], list[bool]]:
        """:meth:`_balance` in plain floats: rotation rows, body acceleration, force, deadzone axes."""
        t = self.cfg.model.thrust
        roll, pitch, yaw = float(att[0]), float(att[1]), float(att[2])
        cr, sr = math.cos(roll), math.sin(roll)
        cp, sp = math.cos(pitch), math.sin(pitch)
        cy, sy = math.cos(yaw), math.sin(yaw)
        rot = ((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
               (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
               (-sp, cp * sr, cp * cr))
        a3 = [float(x) for x in a_ned] + [0.0] * (3 - a_ned.shape[0])
        a_body = [rot[0][j] * a3[0] + rot[1][j] * a3[1] + rot[2][j] * a3[2] for j in range(3)]
        fx = fy = fz = 0.0
        pushes = [False, False, False]
        lo, hi = t.deadzone
        for p, d, ad in zip(pwm, self._dirs, self._absdirs, strict=True):
            th = t.thrust(p)
            fx += th * d[0]
            fy += th * d[1]
            fz += th * d[2]
            if lo <= p <= hi and p != t.neutral:
                pushes = [pushes[j] or ad[j] > 0.0 for j in range(3)]
        m, b = self.cfg.mass, self._biasf
        f = [fx - b[0] - m * a_body[0], fy - b[1] - m * a_body[1], fz - b[2] - m * a_body[2]]
        return rot, a_body, f, pushes

    def _feed(self, now: float, pwm: list[float], att: Array, a_ned: Array, v_ned: Array) -> None:
        """A water-track sample for the drag fit (a refused one is counted; nothing else changes)."""
        assert self.fit is not None
        rot, a_body, f, dz = self._balance(pwm, att, a_ned)
        v3 = np.zeros(3)
        v3[: v_ned.shape[0]] = v_ned
        try:
            self.fit.add(now, f, rot.T @ v3, a_body, tuple(bool(x) for x in dz))
        except DragFitError as exc:
            self.fit_refused += 1
            self.fit_error = str(exc)

    def _thrust(self, pwm: list[float], att: Array, a_ned: Array) -> tuple[Array, Array, Array]:
        """Thrust-model velocity NED [m/s] (3), its covariance and its systematic covariance (3 x 3).
        On the axes where the drag fit is in use its ``k`` replaces the model's and its own relative
        error (``DragFit.sigma_rel``) ``force_rel_sigma`` in the systematic term (docs/currents.md).
        Plain floats per axis (the same arithmetic as :func:`systematic_covariance`)."""
        model, c = self.cfg.model, self.cfg
        rot, a_body, f, dz = self._balance_f(pwm, att, a_ned)
        k, rel = list(self._kf), [c.force_rel_sigma] * 3
        if self.fit is not None:
            for j, (use, kj, bj, sj) in enumerate(self.fit.terms()):
                f[j] -= bj
                if use:
                    k[j], rel[j] = kj, 0.0 if math.isnan(sj) else sj
        extra = [0.0, 0.0, 0.0]
        if c.thruster_rel_sigma > 0.0:
            for p, ad in zip(pwm, self._absdirs, strict=True):
                th = abs(model.thrust.thrust(p))
                for j in range(3):
                    extra[j] += th * ad[j]
            extra = [c.thruster_rel_sigma * e for e in extra]
        u, var, sys_var = [0.0] * 3, [0.0] * 3, [0.0] * 3
        for j in range(3):
            fj, kj = f[j], k[j]
            uj = math.copysign(math.sqrt(abs(fj) / kj), fj) if fj != 0.0 else 0.0
            u[j] = uj
            ma = c.mass * abs(a_body[j])
            du = min(ma / (2.0 * kj * max(abs(uj), 1e-9)), math.sqrt(ma / kj))
            var[j] = c.thrust_sigma ** 2 + (c.accel_share * du) ** 2 + (self._dz2[j] if dz[j] else 0.0)
            df = rel[j] * abs(fj) + c.force_sigma + extra[j]
            ds = min(df / (2.0 * kj * max(abs(uj), 1e-9)), math.sqrt(df / kj))
            sys_var[j] = ds * ds
        v = [rot[i][0] * u[0] + rot[i][1] * u[1] + rot[i][2] * u[2] for i in range(3)]
        return np.array(v), _rotate_diag(rot, var), _rotate_diag(rot, sys_var)


def _rotate_diag(rot: tuple[tuple[float, float, float], ...], d: list[float]) -> Array:
    """``rot @ diag(d) @ rot.T`` (3 x 3), symmetric by construction."""
    out = np.empty((3, 3))
    for i in range(3):
        ri = rot[i]
        for j in range(i, 3):
            rj = rot[j]
            out[i, j] = out[j, i] = ri[0] * d[0] * rj[0] + ri[1] * d[1] * rj[1] + ri[2] * d[2] * rj[2]
    return out


#: [s] a DVL water track older than this is not used (the A50 water-tracks at 2 Hz: three periods)
WATER_TRACK_MAX_AGE = 1.5


@dataclass(slots=True)
class WaterTrack:
    """The latest water track of the DVL client's ``Dvl`` messages (uuv/{v}/dvl): the velocity
    through the water in the DVL's frame (x forward, y right, z down) [m/s] and when it was
    measured [s]. :meth:`ned` turns it into the local NED frame by the vehicle's attitude, while
    it is fresh (:data:`WATER_TRACK_MAX_AGE`). docs/velocity-semantics.md, "The estimator's sources"."""

    body: tuple[float, float, float] | None = None
    stamp: float = -math.inf  # [s] UNIX time of validity
    reports: int = 0  # water-track reports taken
    invalid: int = 0  # water-track reports without a valid velocity

    def update(self, stamp: float, water_velocity: Sequence[float] | None) -> None:
        """A Dvl message in water-track mode: ``water_velocity`` None when it was not valid."""
        if water_velocity is None:
            self.invalid += 1
            self.body = None
            return
        v = _vec("water_velocity", water_velocity, 3)
        self.body, self.stamp = (float(v[0]), float(v[1]), float(v[2])), float(stamp)
        self.reports += 1

    def age(self, now: float) -> float | None:
        return None if self.body is None else now - self.stamp

    def ned(self, now: float, attitude: Sequence[float], n: int) -> tuple[float, ...] | None:
        """The water track in local NED [m/s] (its first ``n`` axes) at ``now`` [s], or None
        when there is none or it is older than :data:`WATER_TRACK_MAX_AGE`."""
        if self.body is None or not -WATER_TRACK_MAX_AGE <= now - self.stamp <= WATER_TRACK_MAX_AGE:
            return None
        att = _vec("attitude", attitude, 3)
        v = tm.rotation(float(att[0]), float(att[1]), float(att[2])) @ np.asarray(self.body)
        return tuple(float(x) for x in v[:n])


def _vec(name: str, v: Sequence[float], n: int | None) -> Array:
    try:
        a = np.asarray(v, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise SourceError(f"{name} must be numbers, got {v!r:.60}") from exc
    if a.ndim != 1 or (n is None and a.shape[0] not in (2, 3)) or (n is not None and a.shape[0] != n):
        want = n if n is not None else "2 or 3"
        raise SourceError(f"{name} must have {want} components, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise SourceError(f"{name} must be finite, got {a.tolist()}")
    return a
