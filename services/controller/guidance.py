"""Path following: the desired over-ground velocity v_d along a Plan's polyline.

The planner gives waypoints [m] (2D or 3D); the paper's v_d is the velocity over ground "along
the optimal path" at the set speed (paper Sec. II-C, the input to eqs. (4)-(5)). This module
turns a position into that v_d with a carrot-chasing (line-of-sight) law:

1. *Progress.* ``s`` [m] is the arc length of the closest point of the path to the vehicle.
   The first command searches the whole path; after that only the bounded window
   ``[s, s + window]`` ahead of the previous progress is searched, so progress is monotonic:
   it never jumps back to an earlier segment and never skips a corner more than ``window``
   ahead (e.g. across a hairpin).
2. *Carrot.* The point ``lookahead`` [m] further along the path (clamped to the goal).
3. *Command.* ``v_d = speed_cmd * unit(carrot - position)``: along the tangent when on the path,
   turned back towards the path when off it, and rounding corners from ``lookahead`` before.
4. *Speed.* ``speed_cmd = speed * min(1, d / slowdown_radius)`` with ``d`` the distance to go,
   so the vehicle with its lagging velocity response stops at the goal without overshoot
   (for a first-order response with time constant tau a ramp of ``slowdown_radius >=
   4 * tau * speed`` is critically damped or slower).
5. *Cross-track feedback* (``cross_gain`` k [1/s] horizontally, ``cross_gain_z`` on the third
   (vertical) axis; default 0 = off): ``v_d += k * (foot - p)`` per axis, ``foot`` the progress
   point on the path, the correction at most ``cross_max`` [m/s] and the plan's speed long (a 0.1 m/s
   inspection goal found 0.17 m off its path is not corrected at 0.5 m/s). The carrot alone turns
   the vehicle back with a gain of only about ``speed / lookahead`` (1.25 /s at 1 m/s and 0.8 m);
   a vehicle whose own velocity loop is slow (ArduSub GUIDED: a 1 m/s target makes 0.61 m/s after
   0.5 s and 0.77 m/s after 10 s, the rest comes from its integrator) leaves the path at every
   corner and whenever the current's share of its thrust changes, and the carrot pulls it back
   slowly. The feedback makes the command grow with the offset, so the autopilot's P term sees
   the offset too. Measured with bench/bench_guidance_offline.py (the simulator's ArduSub model,
   the 2D mission of tests/sitl/test_closed_loop.py in a 0.5 m/s current from 0/90/135/180/270
   deg, 0.1 s telemetry delay), largest cross-track: k = 0: 0.34 m, 1: 0.20 m, 2: 0.17 m, 3:
   0.14 m; the 3D mission of tests/sitl/test_closed_loop_3d.py 0.36 -> 0.18 m with k = 3 and
   k_z = 1. ArduSub's vertical channel holds a depth target itself (PSC_POSZ_P 3 /s on the
   integrated climb rate), so a strong vertical feedback doubles that loop: with k_z = 3 and a
   0.3 s delay the 3D mission leaves its path by 0.37 m, with k_z = 1 by 0.23 m. On the paper's
   first-order vehicle (tau 0.5 s) it gains little (0.16 -> 0.12 m) and with a 0.3 s delay
   k >= 2 makes it oscillate (0.38-0.61 m), so the controller uses it for over-ground vehicles
   only (services.controller.core.ControllerSettings). For a one-point path (holding a position)
   it is a position gain towards the point: holding the goal for 5 s after the arrival, the
   over-ground vehicle stays within 0.20-0.22 m of it with k = 3 against 0.30-0.83 m without.

   Evaluated and not kept (same bench): slowing before corners by the turn angle, ``speed / (1 +
   g * angle)`` over 1.5 m before a vertex, made the over-ground vehicle worse (0.33 m at g = 0,
   0.37 m at g = 2, 0.44 m at g = 4: at low speed the loop's lag in absorbing the current
   weighs more); steering from the position predicted 0.3-1 s ahead with the measured velocity,
   worse (0.37-0.53 m); an outer velocity loop on the measured velocity, faster flights but no
   smaller cross-track (0.16-0.19 m with k = 2).

``arrived`` latches once the vehicle is within ``tolerance`` [m] of the last waypoint.

Pure: numpy and stdlib only, no IO; time is not needed (the law is static in the position).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from protocol.messages import ARRIVAL_TOLERANCE
from services.geometry import closest_on_segments as _closest_on_segments
from services.geometry import polyline_distance

Vec = tuple[float, ...]
Array = NDArray[np.float64]
Points = Sequence[Sequence[float]] | Array  # waypoints [m], one row per point

MAX_WAYPOINTS = 1_000_000
_FEW_SEGMENTS = 16  # a search window of fewer segments is computed in plain floats


def _norm(a: Sequence[float], b: Sequence[float]) -> float:
    """|a - b| of two points in plain floats."""
    return math.sqrt(sum((x - y) * (x - y) for x, y in zip(a, b, strict=True)))


class GuidanceError(ValueError):
    """Waypoints, gains or a position the path follower cannot use."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Guidance:
    """One guidance output.

    ``v_desired``: the paper's v_d, desired velocity over ground [m/s];
    ``cross_track``: distance from the vehicle to the path near its progress point [m];
    ``distance_to_go``: remaining distance to the goal [m] (along the path, or straight when
    past its end); ``segment_index``: the segment holding the progress point;
    ``progress``: arc length of the progress point [m]; ``arrived``: within ``tolerance``
    of the last waypoint (latched).
    """

    v_desired: Vec
    cross_track: float
    distance_to_go: float
    segment_index: int
    progress: float
    arrived: bool


def _check_positive(name: str, x: float, *, allow_zero: bool = False) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) \
            or x < 0.0 or (x == 0.0 and not allow_zero):
        need = ">= 0" if allow_zero else "> 0"
        raise GuidanceError(f"{name} must be a finite number {need}, got {x!r}")
    return float(x)


def as_polyline(waypoints: Points) -> Array:
    """Waypoints [m] as an (n, 2|3) float array without repeated consecutive points.

    Raises :class:`GuidanceError` for an empty, ragged, non-finite or wrongly shaped list.
    """
    try:
        pts = np.asarray(waypoints, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise GuidanceError(f"waypoints must be a list of [x, y(, z)] positions: {exc}") from exc
    if pts.ndim != 2 or pts.shape[0] == 0 or pts.shape[1] not in (2, 3):
        raise GuidanceError(f"waypoints must have shape (n, 2) or (n, 3), got {pts.shape}")
    if pts.shape[0] > MAX_WAYPOINTS:
        raise GuidanceError(f"at most {MAX_WAYPOINTS} waypoints, got {pts.shape[0]}")
    if not np.all(np.isfinite(pts)):
        raise GuidanceError("waypoints must be finite")
    if pts.shape[0] > 1:
        keep = np.ones(pts.shape[0], dtype=bool)
        keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9
        pts = pts[keep]
    return pts


def cross_track_distance(point: Sequence[float], waypoints: Points) -> float:
    """Distance [m] from ``point`` to the nearest point of the polyline ``waypoints`` [m]."""
    pts = as_polyline(waypoints)
    p = np.asarray(point, dtype=np.float64)
    if p.shape != (pts.shape[1],) or not np.all(np.isfinite(p)):
        raise GuidanceError(f"point must be {pts.shape[1]} finite coordinates, got {point!r}")
    return polyline_distance(p, pts)


def max_cross_track(track: Points, waypoints: Points) -> float:
    """The largest :func:`cross_track_distance` [m] over the points of ``track``."""
    pts = as_polyline(waypoints)
    return max((cross_track_distance(p, pts) for p in track), default=0.0)


class PathFollower:
    """Carrot-chasing path follower over a polyline (see the module docstring).

    ``waypoints`` [m]; ``speed``: desired speed over ground |v_d| [m/s]; ``lookahead``: carrot
    distance along the path [m]; ``tolerance``: arrival radius [m]; ``slowdown_radius``: the
    linear speed ramp before the goal [m] (0 = none); ``window``: how far ahead of the previous
    progress the closest point is searched [m] (default ``2 * lookahead``).

    ``cross_gain``, ``cross_gain_z`` (default ``cross_gain``) [1/s] and ``cross_max`` [m/s]: the
    cross-track feedback (module docstring, item 5; 0 = off).

    The defaults (lookahead 0.8 m, slowdown radius 2 m) keep a vehicle with a 0.5 s first-order
    velocity response at 1 m/s within 0.3 m of the path at 45 and 90 degree corners (about
    0.16 m with an exact current estimate; see tests/unit/services/controller/test_guidance.py). On a
    straight line the cross-track error then decays like a damped oscillator ``tau e'' + e' + (speed /
    lookahead) e = 0`` (damping ratio about 0.6).
    """

    def __init__(self, waypoints: Points, speed: float, *,
                 lookahead: float = 0.8, tolerance: float = ARRIVAL_TOLERANCE, slowdown_radius: float = 2.0,
                 window: float | None = None, cross_gain: float = 0.0, cross_gain_z: float | None = None,
                 cross_max: float = 1.0) -> None:
        self.points = as_polyline(waypoints)
        self.ndim = int(self.points.shape[1])
        self.speed = _check_positive("speed", speed)
        self.lookahead = _check_positive("lookahead", lookahead)
        self.tolerance = _check_positive("tolerance", tolerance)
        self.slowdown_radius = _check_positive("slowdown_radius", slowdown_radius, allow_zero=True)
        self.window = _check_positive("window", 2.0 * self.lookahead if window is None else window)
        self.cross_gain = _check_positive("cross_gain", cross_gain, allow_zero=True)
        self.cross_gain_z = _check_positive("cross_gain_z", self.cross_gain if cross_gain_z is None
                                            else cross_gain_z, allow_zero=True)
        self.cross_max = _check_positive("cross_max", cross_max)

        seg = np.diff(self.points, axis=0)
        self._seg_len = np.linalg.norm(seg, axis=1)
        self._cum = np.concatenate(([0.0], np.cumsum(self._seg_len)))
        self._cum_list: list[float] = self._cum.tolist()
        # the same in plain floats for each tick's few segments (numpy costs more than it saves there)
        self._pts: list[tuple[float, ...]] = [tuple(q) for q in self.points.tolist()]
        self._seg_len_list: list[float] = self._seg_len.tolist()
        self.length = float(self._cum[-1])
        self._s = 0.0
        self._seg = 0
        self._located = False  # the first command searches the whole path
        self._arrived = False

    # ----------------------------------------------------------------- geometry
    def point_at(self, s: float) -> Array:
        """The path point at arc length ``s`` [m] (clamped to the ends)."""
        if self.points.shape[0] == 1 or s <= 0.0:
            return self.points[0].copy()
        if s >= self.length:
            return self.points[-1].copy()
        i = min(bisect.bisect_right(self._cum_list, s) - 1, len(self._seg_len) - 1)
        t = (s - self._cum[i]) / self._seg_len[i]
        return np.asarray(self.points[i] + t * (self.points[i + 1] - self.points[i]))

    def _point(self, s: float) -> tuple[float, ...]:
        """:meth:`point_at` in plain floats."""
        pts = self._pts
        if len(pts) == 1 or s <= 0.0:
            return pts[0]
        if s >= self.length:
            return pts[-1]
        i = min(bisect.bisect_right(self._cum_list, s) - 1, len(self._seg_len_list) - 1)
        t = (s - self._cum_list[i]) / self._seg_len_list[i]
        a, b = pts[i], pts[i + 1]
        return tuple(x + t * (y - x) for x, y in zip(a, b, strict=True))

    @property
    def progress(self) -> float:
        """Arc length [m] of the progress point (monotonic)."""
        return self._s

    @property
    def arrived(self) -> bool:
        return self._arrived

    def _advance(self, p: tuple[float, ...]) -> float:
        """Move the progress to the path point closest to ``p`` within ``[s, s + window]``
        and return its distance [m] (the cross-track error)."""
        if len(self._pts) == 1:
            return _norm(p, self._pts[0])
        last = len(self._seg_len_list) - 1
        s_hi = min(self.length, self._s + self.window) if self._located else self.length
        self._located = True
        lo = self._seg
        hi = max(lo, min(last, bisect.bisect_left(self._cum_list, s_hi) - 1))
        if hi - lo < _FEW_SEGMENTS:
            return self._advance_few(p, lo, hi, s_hi, last)
        return self._advance_many(np.asarray(p, dtype=np.float64), lo, hi, s_hi, last)

    def _advance_few(self, p: tuple[float, ...], lo: int, hi: int, s_hi: float, last: int) -> float:
        """:meth:`_advance` over the segments ``lo..hi`` in plain floats (each tick's case: the
        window holds a few segments), the same arithmetic as :func:`services.geometry.closest_on_segments`."""
        pts, cum, seg_len = self._pts, self._cum_list, self._seg_len_list
        best_d, best_s = math.inf, 0.0
        for i in range(lo, hi + 1):
            t_lo = min(max((self._s - cum[lo]) / seg_len[lo], 0.0), 1.0) if i == lo else 0.0
            t_hi = min(max((s_hi - cum[hi]) / seg_len[hi], 0.0), 1.0) if i == hi else 1.0
            a, b = pts[i], pts[i + 1]
            ab = [y - x for x, y in zip(a, b, strict=True)]
            den = sum(c * c for c in ab)
            t = sum((q - x) * c for q, x, c in zip(p, a, ab, strict=True)) / (den if den > 0.0 else 1.0)
            t = min(max(t, t_lo), t_hi)
            e = [x + t * c - q for x, c, q in zip(a, ab, p, strict=True)]
            d = math.sqrt(sum(x * x for x in e))
            if d < best_d:
                best_d, best_s = d, cum[i] + t * seg_len[i]
        if best_s > self._s:
            self._s = min(best_s, s_hi)
            self._seg = min(last, max(lo, bisect.bisect_right(cum, self._s) - 1))
        return best_d

    def _advance_many(self, p: Array, lo: int, hi: int, s_hi: float, last: int) -> float:
        """:meth:`_advance` over the segments ``lo..hi``, vectorised (the first search, a long window)."""
        seg_len = self._seg_len[lo:hi + 1]
        t_lo = np.zeros(hi - lo + 1)
        t_hi = np.ones(hi - lo + 1)
        t_lo[0] = (self._s - self._cum[lo]) / seg_len[0]
        t_hi[-1] = (s_hi - self._cum[hi]) / seg_len[-1]
        t, dist = _closest_on_segments(p, self.points[lo:hi + 1], self.points[lo + 1:hi + 2],
                                       np.clip(t_lo, 0.0, 1.0), np.clip(t_hi, 0.0, 1.0))
        k = int(np.argmin(dist))
        s_new = float(self._cum[lo + k] + t[k] * seg_len[k])
        if s_new > self._s:
            self._s = min(s_new, s_hi)
            self._seg = min(last, max(lo, bisect.bisect_right(self._cum_list, self._s) - 1))
        return float(dist[k])

    # ----------------------------------------------------------------- the law
    def command(self, position: Sequence[float]) -> Guidance:
        """The desired over-ground velocity v_d [m/s] at ``position`` [m] (the law is static in
        the position: no time argument)."""
        try:
            p = tuple(float(x) for x in position)
        except (TypeError, ValueError) as exc:
            raise GuidanceError(f"position must be {self.ndim} finite coordinates, got {position!r}") from exc
        if len(p) != self.ndim or not all(math.isfinite(x) for x in p):
            raise GuidanceError(f"position must be {self.ndim} finite coordinates, got {position!r}")
        cross = self._advance(p)
        to_goal = _norm(self._pts[-1], p)
        dist_to_go = max(self.length - self._s, to_goal)
        if to_goal <= self.tolerance:
            self._arrived = True

        carrot = self._point(self._s + self.lookahead)
        d = [c - x for c, x in zip(carrot, p, strict=True)]
        nd = math.sqrt(sum(x * x for x in d))
        if nd < 1e-9:  # on the goal itself
            return Guidance(v_desired=(0.0,) * self.ndim, cross_track=cross,
                            distance_to_go=dist_to_go, segment_index=self._seg, progress=self._s,
                            arrived=self._arrived)
        v = self.speed
        if self.slowdown_radius > 0.0:
            v = min(v, self.speed * dist_to_go / self.slowdown_radius)
        k = v / nd
        vec = [k * x for x in d]
        if self.cross_gain > 0.0 or self.cross_gain_z > 0.0:
            gains = (self.cross_gain, self.cross_gain, self.cross_gain_z)
            fix = [(f - x) * g for f, x, g in zip(self._point(self._s), p, gains, strict=False)]
            nf = math.sqrt(sum(x * x for x in fix))
            limit = min(self.cross_max, self.speed)  # a slow plan is not left at a sprint
            if nf > limit:
                fix = [x * (limit / nf) for x in fix]
            vec = [x + f for x, f in zip(vec, fix, strict=True)]
        v_d = tuple(vec)
        return Guidance(v_desired=v_d, cross_track=cross, distance_to_go=dist_to_go,
                        segment_index=self._seg, progress=self._s, arrived=self._arrived)
