"""Current compensation: the paper's parallelogram law, eqs. (4)-(5), with saturation.

The vehicle should move over ground with the desired velocity ``v_d`` (along the planned path
at the goal's speed). The water current ``v_cur`` adds to whatever the vehicle does through the
water, so the velocity to command through the water is (paper eq. (4) in 2D, eq. (5) in 3D)::

    v_plan = v_d - v_cur        so that        v_plan + v_cur = v_d

With ``compensation=False`` the command is ``v_d`` as is (the paper's BNNP baseline).

Saturation. The vehicle cannot exceed ``max_speed`` [m/s] through the water. When
``|v_d - v_cur| > max_speed`` the law keeps the over-ground track *direction* and lowers the
over-ground speed: it commands ``v_plan = s * v_d - v_cur`` with the largest ``s`` in [0, 1]
such that ``|s * v_d - v_cur| <= max_speed`` (a quadratic in ``s``, solved in closed form).
When no such ``s`` exists (the current is faster than the vehicle and not along the track)
the best the vehicle can do is to oppose the current at full speed; the result is flagged
``feasible=False``.

Pure: numpy-free, stdlib only, no IO. Every input is checked; non-finite values raise
:class:`CompensationError`, so the result never holds NaN.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Sequence
from dataclasses import dataclass

Vec = tuple[float, ...]

_EPS = 1e-12  # [m/s] speeds below this count as zero


class CompensationError(ValueError):
    """Inputs the compensation law cannot use (non-finite, wrong length, bad max speed)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Compensation:
    """One compensated command and its parts (all [m/s], map frame).

    ``v_desired``: the paper's v_d, the wanted velocity over ground;
    ``v_current``: v_cur, the water current used;
    ``v_plan``: the velocity to command through the water (eqs. 4-5, saturated);
    ``saturated``: True when ``v_plan`` had to be limited to ``max_speed``;
    ``scale``: the factor ``s`` applied to ``v_d`` (1.0 unless saturated; 0.0 when infeasible);
    ``feasible``: False when even holding position (s = 0) is beyond ``max_speed``.
    """

    v_desired: Vec
    v_current: Vec
    v_plan: Vec
    saturated: bool
    scale: float
    feasible: bool = True

    @property
    def v_ground(self) -> Vec:
        """The over-ground velocity this command yields in the given current [m/s]:
        ``v_plan + v_cur`` (equals ``v_d`` when compensated and not saturated)."""
        return tuple(p + c for p, c in zip(self.v_plan, self.v_current, strict=True))


def _checked(v_desired: Sequence[float], v_current: Sequence[float],
             max_speed: float) -> tuple[Vec, Vec]:
    """The two velocities, checked finite and of one length, and ``max_speed`` > 0 [m/s]."""
    vd = _vec("v_desired", v_desired)
    vc = _vec("v_current", v_current)
    if len(vd) != len(vc):
        raise CompensationError(f"v_desired has {len(vd)} components but v_current has {len(vc)}")
    if isinstance(max_speed, bool) or not isinstance(max_speed, (int, float)) \
            or not math.isfinite(max_speed) or max_speed <= 0.0:
        raise CompensationError(f"max_speed must be a finite number > 0 [m/s], got {max_speed!r}")
    return vd, vc


def _vec(name: str, v: Sequence[float]) -> Vec:
    if type(v) is tuple and 2 <= len(v) <= 3 and all(type(x) is float and math.isfinite(x) for x in v):
        return v  # already what the checks below make of it (every tick: no copy)
    try:
        out = tuple(float(x) for x in v)
    except (TypeError, ValueError) as exc:
        raise CompensationError(f"{name} must be a sequence of numbers, got {v!r:.60}") from exc
    if len(out) not in (2, 3):
        raise CompensationError(f"{name} must have 2 or 3 components, got {len(out)}")
    if not all(math.isfinite(x) for x in out):
        raise CompensationError(f"{name} must be finite, got {out!r}")
    return out


def _dot(a: Vec, b: Vec) -> float:
    """``a . b`` of two vectors of one length (checked by the callers)."""
    return sum(map(operator.mul, a, b))


def _norm(a: Vec) -> float:
    return math.sqrt(_dot(a, a))


def _limit(v: Vec, max_speed: float) -> Vec:
    """``v`` shortened to ``max_speed`` if rounding left it a hair longer."""
    n = _norm(v)
    if n <= max_speed or n < _EPS:
        return v
    k = max_speed / n
    return tuple(x * k for x in v)


def largest_scale(v_desired: Vec, v_current: Vec, max_speed: float) -> float | None:
    """The largest ``s`` in [0, 1] with ``|s * v_d - v_cur| <= max_speed``, or None if none.

    ``|s d - c|^2 <= m^2``  <=>  ``|d|^2 s^2 - 2 (d.c) s + (|c|^2 - m^2) <= 0``: the feasible
    set is the interval between the two roots; the answer is its upper end clipped to 1.
    """
    dd = _dot(v_desired, v_desired)
    dc = _dot(v_desired, v_current)
    cc = _dot(v_current, v_current) - max_speed * max_speed
    if dd < _EPS * _EPS:  # no desired motion: feasible iff holding position is
        return 1.0 if cc <= 0.0 else None
    disc = dc * dc - dd * cc
    if disc < 0.0:
        return None
    root = math.sqrt(disc)
    lo, hi = (dc - root) / dd, (dc + root) / dd
    if hi < 0.0 or lo > 1.0:
        return None
    return min(1.0, hi)


def compensate(v_desired: Sequence[float], v_current: Sequence[float], *, max_speed: float,
               compensation: bool = True) -> Compensation:
    """The command through the water for over-ground velocity ``v_desired`` in current
    ``v_current`` (both [m/s], 2 or 3 components): paper eqs. (4)-(5), ``v_plan = v_d - v_cur``,
    saturated at ``max_speed`` [m/s] by scaling ``v_d`` (see the module docstring).

    With ``compensation=False`` (BNNP baseline) ``v_plan = v_d``, only shortened to
    ``max_speed`` if it is longer. Raises :class:`CompensationError` on bad input.
    """
    vd, vc = _checked(v_desired, v_current, max_speed)
    m = float(max_speed)

    if not compensation:
        n = _norm(vd)
        if n <= m:
            return Compensation(v_desired=vd, v_current=vc, v_plan=vd, saturated=False, scale=1.0)
        s = m / n
        return Compensation(v_desired=vd, v_current=vc, v_plan=_limit(tuple(s * x for x in vd), m),
                            saturated=True, scale=s)

    # eqs. (4)-(5): v_plan = v_d - v_cur
    v_plan = tuple(d - c for d, c in zip(vd, vc, strict=True))
    if _norm(v_plan) <= m:
        return Compensation(v_desired=vd, v_current=vc, v_plan=v_plan, saturated=False, scale=1.0)

    s_max = largest_scale(vd, vc, m)
    if s_max is not None:
        v_plan = _limit(tuple(s_max * d - c for d, c in zip(vd, vc, strict=True)), m)
        return Compensation(v_desired=vd, v_current=vc, v_plan=v_plan, saturated=True, scale=s_max)

    # infeasible: the current is faster than the vehicle; oppose it at full speed
    nc = _norm(vc)
    v_plan = tuple(-m * c / nc for c in vc)
    return Compensation(v_desired=vd, v_current=vc, v_plan=v_plan, saturated=True, scale=0.0,
                        feasible=False)


# ----------------------------------------------------------------------------- feasibility
@dataclass(frozen=True, slots=True, kw_only=True)
class Feasibility:
    """Can the vehicle make good a positive speed over ground along ``v_d``'s direction ``u``?

    With the current split into ``along = v_cur . u`` and ``cross = |v_cur - along u|`` [m/s],
    an over-ground velocity ``g u`` needs the through-water velocity ``g u - v_cur``, of length
    ``sqrt((g - along)^2 + cross^2)``; it is reachable iff ``|g - along| <= r`` with
    ``r = sqrt(max_speed^2 - cross^2)``. A positive ``g`` is reachable iff ``cross < max_speed``
    and ``along + r > 0`` (the current neither crosses the path faster than the vehicle can go
    nor pushes back harder than it can go). ``scale`` is ``g / |v_d|`` for the reachable ``g``
    nearest ``|v_d|`` (1.0 when ``v_d`` itself is reachable, 0.0 when nothing is). With
    ``v_d = 0`` (holding) the direction is undefined: feasible iff ``|v_cur| <= max_speed``,
    ``along = 0``, ``cross = |v_cur|``.
    """

    feasible: bool
    along: float  # [m/s] current component along v_d (negative: pushes back)
    cross: float  # [m/s] current component across v_d
    scale: float  # over-ground speed factor on v_d
    max_speed: float  # [m/s] the vehicle's top speed through the water


def feasibility(v_desired: Sequence[float], v_current: Sequence[float], *, max_speed: float,
                margin: float = 0.0) -> Feasibility:
    """See :class:`Feasibility`. ``margin`` in [0, 1): the verdict is taken against
    ``max_speed * (1 - margin)`` (a hysteresis band for the caller); ``scale`` always against
    ``max_speed``. Raises :class:`CompensationError` on bad input."""
    vd, vc = _checked(v_desired, v_current, max_speed)
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0.0 <= margin < 1.0:
        raise CompensationError(f"margin must be a number in [0, 1), got {margin!r}")
    m = float(max_speed)
    mv = m * (1.0 - float(margin))
    nd = _norm(vd)
    if nd < _EPS:
        nc = _norm(vc)
        return Feasibility(feasible=nc <= mv, along=0.0, cross=nc, scale=1.0, max_speed=m)
    u = tuple(x / nd for x in vd)
    along = _dot(vc, u)
    cross = _norm(tuple(c - along * x for c, x in zip(vc, u, strict=True)))
    ok = cross < mv and along + math.sqrt(max(0.0, mv * mv - cross * cross)) > _EPS
    if not ok:
        return Feasibility(feasible=False, along=along, cross=cross, scale=0.0, max_speed=m)
    r = math.sqrt(max(0.0, m * m - cross * cross))
    g = min(max(nd, along - r, 0.0), along + r)
    return Feasibility(feasible=True, along=along, cross=cross, scale=g / nd, max_speed=m)


def best_reachable(v_desired: Sequence[float], v_current: Sequence[float], *,
                   max_speed: float) -> tuple[Vec, Vec]:
    """The most progress along ``v_d``'s direction ``u`` when nothing positive is feasible:
    full speed through the water along ``u``. Returns (through-water ``max_speed * u``,
    over-ground ``max_speed * u + v_cur``) [m/s]; with ``v_d = 0`` (no direction) the
    through-water velocity is zero."""
    vd = _vec("v_desired", v_desired)
    vc = _vec("v_current", v_current)
    nd = _norm(vd)
    if nd < _EPS:
        w = (0.0,) * len(vd)
    else:
        w = tuple(float(max_speed) * x / nd for x in vd)
    return w, tuple(a + c for a, c in zip(w, vc, strict=True))
