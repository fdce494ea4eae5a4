"""Vehicle kinematics and collision detection of the simulator (pure: numpy + stdlib).

State lives in the vehicle's local NED frame (x north, y east, z down) in 2D or 3D, matching the map.

Motion model (per axis, over a step ``dt`` with the command and the current held constant):

* the command through the water ``u`` [m/s] is saturated to ``|u| <= max_speed``;
* the velocity through the water ``w`` follows it with a first-order response of time
  constant ``tau`` [s]: ``dw/dt = (u - w) / tau``, solved exactly:
  ``w(dt) = u + (w0 - u) exp(-dt / tau)``;
* the velocity over ground is ``w + c`` with ``c`` the water current [m/s];
* the position integrates it exactly:
  ``p(dt) = p0 + (u + c) dt + (w0 - u) tau (1 - exp(-dt / tau))``.

``tau = 0`` is an ideal vehicle (``w = u`` at once). Since ``|w0|`` and ``|u|`` are within
``max_speed``, every intermediate ``w`` is a convex combination of them and stays within it.

Collisions: grid cell ``(i, j[, k])`` is a square/cube of side ``cell_size`` centred at
``(i, j[, k]) * cell_size + origin`` (``origin``: where the map's cell 0 lies in the local
frame); outside the grid counts as an obstacle. The straight segment from
the old to the new position is traced through the grid (Amanatides & Woo's voxel traversal);
if it enters an obstacle cell the vehicle **stops at that cell's boundary** (backed off by
:data:`STANDOFF` so it stays in the free cell), its velocity through the water is zeroed and
the step reports a collision. A vehicle that starts a step inside an obstacle moves freely (so
it can get out) but that step reports a collision.

The hull (``ObstacleMap(radius=r)``, ``r > 0``; the scenario's ``[vehicle] radius``): the vehicle is a
disc (2D) or ball (3D) of radius ``r`` [m] about its position, whatever its heading (the hull's
circumscribed radius: docs/planner.md, "The vehicle's size"). It collides when the disc/ball overlaps an
obstacle cell or leaves the map (the distance from the centre to the cell's square/cube, or to the map's
edge, is less than ``r``: :meth:`ObstacleMap.hull_overlaps`). A step is checked at points at most
``min(r / 2, cell_size / 4)`` apart along it (a physics step is shorter: 4 cm at 2 m/s and 50 Hz, so
it is checked at its end), and a contact is located by bisection to within :data:`STANDOFF`; the
vehicle then stops there as above. ``r = 0`` is the point rule, bit for bit. One rule for both simulated
vehicles: the emulator's (``sim.world``) and the JSON physics' (``sim.json_fdm``) call
:meth:`ObstacleMap.trace`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from services.planner.inflate import inflate

STANDOFF = 1e-6  # [m] distance kept from an obstacle boundary after a collision


@dataclass(frozen=True, slots=True)
class BodyState:
    """Vehicle state: position [m], velocity through the water [m/s], sim time [s]."""

    position: np.ndarray
    water_velocity: np.ndarray
    t: float = 0.0

    @staticmethod
    def at(position: tuple[float, ...] | np.ndarray, t: float = 0.0) -> BodyState:
        p = np.asarray(position, dtype=float).copy()
        return BodyState(position=p, water_velocity=np.zeros_like(p), t=t)


@dataclass(frozen=True, slots=True)
class StepResult:
    """One step: the new state, the velocity over ground during it [m/s], a collision flag."""

    state: BodyState
    ground_velocity: np.ndarray
    collided: bool


def saturate(v: np.ndarray, limit: float) -> np.ndarray:
    """``v`` scaled down to norm ``limit`` [m/s] if longer."""
    n = float(np.linalg.norm(v))
    return v * (limit / n) if n > limit > 0.0 else (np.zeros_like(v) if limit <= 0.0 else v)


def step(state: BodyState, dt: float, v_cmd_water: np.ndarray | tuple[float, ...],
         current: np.ndarray | tuple[float, ...], *, tau: float = 0.5, max_speed: float = 2.0,
         grid: ObstacleMap | None = None) -> StepResult:
    """Advance ``state`` by ``dt`` [s] under a command through the water ``v_cmd_water`` [m/s]
    and a water current ``current`` [m/s] (module docstring). With ``grid`` the move is checked
    for collisions."""
    if not (math.isfinite(dt) and dt >= 0.0):
        raise ValueError(f"dt must be a finite, non-negative number of seconds, got {dt}")
    u = np.asarray(v_cmd_water, dtype=float)
    c = np.asarray(current, dtype=float)
    n = state.position.shape[0]
    if u.shape != (n,) or c.shape != (n,):
        raise ValueError(f"command and current need {n} components, got {u.shape} and {c.shape}")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(c))):
        raise ValueError("command and current must be finite")
    u = saturate(u, max_speed)
    w0 = state.water_velocity
    if tau <= 0.0 or dt == 0.0:
        decay, lag = (0.0, 0.0) if tau <= 0.0 else (1.0, 0.0)
    else:
        decay = math.exp(-dt / tau)
        lag = tau * (1.0 - decay)
    w1 = u + (w0 - u) * decay
    p1 = state.position + (u + c) * dt + (w0 - u) * lag
    v_ground = (p1 - state.position) / dt if dt > 0.0 else w1 + c
    collided = False
    if grid is not None:
        hit, p_stop = grid.trace(state.position, p1)
        if hit:
            collided = True
            p1 = p_stop
            w1 = np.zeros_like(w1)
            v_ground = (p1 - state.position) / dt if dt > 0.0 else np.zeros_like(w1)
    return StepResult(BodyState(position=p1, water_velocity=w1, t=state.t + dt), v_ground, collided)


class ObstacleMap:
    """An occupancy grid ``occ[x, y(, z)]`` (nonzero = obstacle) with cells of ``cell_size`` [m], and
    the hull's ``radius`` [m] (0: a point vehicle; module docstring)."""

    def __init__(self, occupancy: np.ndarray, cell_size: float = 1.0,
                 origin: tuple[float, ...] | None = None, radius: float = 0.0) -> None:
        occ = np.asarray(occupancy)
        if occ.ndim not in (2, 3) or min(occ.shape) < 1:
            raise ValueError(f"occupancy must be a non-empty 2D or 3D array, got shape {occ.shape}")
        if not (math.isfinite(cell_size) and cell_size > 0.0):
            raise ValueError(f"cell_size must be a positive number of metres, got {cell_size}")
        self.occ = occ.astype(bool)
        self.cell_size = float(cell_size)
        self.ndim = occ.ndim
        self.shape = occ.shape
        self.origin = np.zeros(occ.ndim) if origin is None else np.asarray(origin, dtype=float)
        if isinstance(radius, bool) or not (math.isfinite(radius) and radius >= 0.0):
            raise ValueError(f"radius must be a finite number of metres >= 0, got {radius!r}")
        self.radius = float(radius)
        #: cells where a hull centred anywhere in them may overlap something (their centre is within
        #: radius + half a cell diagonal of an obstacle or the edge): elsewhere no exact check is needed
        self._near = (inflate(self.occ, self.radius / self.cell_size + 0.5 * math.sqrt(self.ndim))
                      if self.radius > 0.0 else self.occ)
        self._o = tuple(float(x) for x in self.origin)

    def cell_of(self, p: np.ndarray | tuple[float, ...]) -> tuple[int, ...]:
        """The cell holding point ``p`` [m] (may lie outside the grid)."""
        g = (np.asarray(p, dtype=float) - self.origin) / self.cell_size + 0.5
        return tuple(int(math.floor(x)) for x in g)

    def blocked(self, cell: tuple[int, ...]) -> bool:
        """True for an obstacle cell or a cell outside the grid."""
        if any(i < 0 or i >= n for i, n in zip(cell, self.shape, strict=True)):
            return True
        return bool(self.occ[cell])

    def free_at(self, p: np.ndarray | tuple[float, ...]) -> bool:
        """The vehicle at ``p`` [m] touches nothing: its cell is free (a point), or its hull overlaps
        no obstacle cell and stays in the map."""
        return not self.hull_overlaps(p) if self.radius > 0.0 else not self.blocked(self.cell_of(p))

    def hull_overlaps(self, p: np.ndarray | tuple[float, ...]) -> bool:
        """True when the hull, a disc/ball of ``radius`` centred at ``p`` [m], overlaps an obstacle
        cell or the outside of the map (a distance below ``radius``; a touch is no overlap)."""
        cs = self.cell_size
        cell = tuple(math.floor((float(x) - o) / cs + 0.5) for x, o in zip(p, self._o, strict=True))
        if any(i < 0 or i >= n for i, n in zip(cell, self.shape, strict=True)):
            return True  # the centre is outside the map
        if not self._near[cell]:
            return False
        r = self.radius / self.cell_size
        rr = r * r
        # grid coordinates: cell i spans [i - 1/2, i + 1/2]
        g = [(float(x) - o) / self.cell_size for x, o in zip(p, self._o, strict=True)]
        if any(x + 0.5 < r or n - 0.5 - x < r for x, n in zip(g, self.shape, strict=True)):
            return True  # the hull leaves the map
        occ = self.occ
        for c in itertools.product(*(range(math.floor(x - r + 0.5), math.floor(x + r + 0.5) + 1) for x in g)):
            if occ[c] and sum(max(abs(x - i) - 0.5, 0.0) ** 2 for x, i in zip(g, c, strict=True)) < rr:
                return True
        return False

    def clearance(self, p: np.ndarray | tuple[float, ...]) -> float:
        """[m] how far the hull at ``p`` is from the nearest obstacle cell or the map's edge: the
        distance from ``p`` to them less ``radius`` (negative: overlapping). For analysis (every
        obstacle cell is measured), not for the physics loop."""
        g = (np.asarray(p, dtype=float) - self.origin) / self.cell_size
        d = float(min(np.min(g + 0.5), np.min(np.asarray(self.shape) - 0.5 - g)))
        cells = np.argwhere(self.occ)
        if len(cells):
            gap = np.maximum(np.abs(cells - g) - 0.5, 0.0)
            d = min(d, float(np.sqrt(np.einsum("ij,ij->i", gap, gap)).min()))
        return d * self.cell_size - self.radius

    def trace(self, p0: np.ndarray, p1: np.ndarray) -> tuple[bool, np.ndarray]:
        """Trace the segment ``p0 -> p1`` [m]: ``(True, stop point)`` if it enters a blocked
        cell (stop point on that cell's boundary less :data:`STANDOFF`), else ``(False, p1)``.
        With a hull: ``(True, the last point of no overlap)`` if the hull comes to overlap an
        obstacle cell or the map's edge along the segment (module docstring)."""
        p0 = np.asarray(p0, dtype=float)
        p1 = np.asarray(p1, dtype=float)
        if self.radius > 0.0:
            return self._trace_hull(p0, p1)
        cell = list(self.cell_of(p0))
        if self.blocked(tuple(cell)):
            return True, p1.copy()
        g0 = (p0 - self.origin) / self.cell_size + 0.5  # grid coordinates: cell i spans [i, i + 1)
        d = (p1 - p0) / self.cell_size
        last = self.cell_of(p1)
        steps = [0] * self.ndim
        t_max = [math.inf] * self.ndim
        t_delta = [math.inf] * self.ndim
        for a in range(self.ndim):
            if d[a] > 0.0:
                steps[a] = 1
                t_max[a] = (cell[a] + 1 - g0[a]) / d[a]
                t_delta[a] = 1.0 / d[a]
            elif d[a] < 0.0:
                steps[a] = -1
                t_max[a] = (cell[a] - g0[a]) / d[a]
                t_delta[a] = -1.0 / d[a]
        cap = sum(abs(e - s) for e, s in zip(last, cell, strict=True)) + self.ndim + 1
        for _ in range(cap):  # one iteration per cell boundary crossed
            a = min(range(self.ndim), key=t_max.__getitem__)
            t = t_max[a]
            if t > 1.0:
                break
            cell[a] += steps[a]
            if self.blocked(tuple(cell)):
                length = float(np.linalg.norm(p1 - p0))
                back = min(t, STANDOFF / length) if length > 0.0 else 0.0
                return True, p0 + (p1 - p0) * (t - back)
            t_max[a] += t_delta[a]
        return False, p1.copy()

    def _trace_hull(self, p0: np.ndarray, p1: np.ndarray) -> tuple[bool, np.ndarray]:
        if self.hull_overlaps(p0):
            return True, p1.copy()
        d = p1 - p0
        length = float(np.linalg.norm(d))
        n = max(1, math.ceil(length / min(0.5 * self.radius, 0.25 * self.cell_size)))
        free = 0.0
        for k in range(1, n + 1):
            hit = k / n
            if self.hull_overlaps(p0 + d * hit):
                while (hit - free) * length > STANDOFF:
                    mid = 0.5 * (free + hit)
                    if self.hull_overlaps(p0 + d * mid):
                        hit = mid
                    else:
                        free = mid
                return True, p0 + d * free
            free = hit
        return False, p1.copy()
