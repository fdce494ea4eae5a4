"""Point-to-polyline geometry and the crab law, shared by the planner and the controller (numpy only, no IO).

A polyline is an (n, 2|3) array of points [m or cells, any consistent unit]; one point is a degenerate
polyline.  Distances are Euclidean.  :func:`crab_ground_speed` is the over-ground speed a vehicle makes good
along a direction in a current (docs/planner.md, "Current-aware costs"); it is plain ``math`` so that the
planner's compiled kernels compile this very function.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def closest_on_segments(p: Array, a: Array, b: Array, t_lo: Array | float = 0.0,
                        t_hi: Array | float = 1.0) -> tuple[Array, Array]:
    """For segments ``a[i] -> b[i]`` restricted to parameters ``[t_lo[i], t_hi[i]]``: the parameter t of
    the point closest to ``p`` and its distance (vectorised over the segments)."""
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    t = np.einsum("ij,ij->i", p - a, ab) / np.where(den > 0.0, den, 1.0)
    t = np.minimum(np.maximum(t, t_lo), t_hi)
    q = a + t[:, None] * ab
    return t, np.linalg.norm(q - p, axis=1)


def closest_on_polyline(p: Sequence[float] | Array, waypoints: Sequence[Sequence[float]] | Array
                        ) -> tuple[float, int, float]:
    """``(distance, i, t)``: the distance from ``p`` to the polyline and where its closest point lies,
    ``waypoints[i] + t (waypoints[i + 1] - waypoints[i])`` (the first such segment; ``i = 0, t = 0`` for a
    single point)."""
    q = np.asarray(p, dtype=np.float64)
    w = np.asarray(waypoints, dtype=np.float64)
    if len(w) == 1:
        return float(np.linalg.norm(q - w[0])), 0, 0.0
    t, dist = closest_on_segments(q, w[:-1], w[1:])
    i = int(np.argmin(dist))
    return float(dist[i]), i, float(t[i])


def polyline_distance(p: Sequence[float] | Array, waypoints: Sequence[Sequence[float]] | Array) -> float:
    """Distance from ``p`` to the nearest point of the polyline through ``waypoints``."""
    return closest_on_polyline(p, waypoints)[0]


def remaining_length(p: Sequence[float] | Array, waypoints: Sequence[Sequence[float]] | Array) -> float:
    """Distance from ``p`` to the polyline's closest point plus the polyline's length from there to its
    end."""
    w = np.asarray(waypoints, dtype=np.float64)
    d, i, t = closest_on_polyline(p, w)
    if len(w) == 1:
        return d
    seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
    return float(d + (1.0 - t) * seg[i] + seg[i + 1:].sum())


def crab_ground_speed(along: float, current_sq: float, speed: float) -> float:
    """The largest over-ground speed g [m/s] along a unit direction u with ``speed`` V through the water in a
    current c: ``g = c.u + sqrt(V^2 - |c|^2 + (c.u)^2)`` (``along`` = c.u, ``current_sq`` = |c|^2).

    This is the law of ``services.controller.compensation.Feasibility`` (``along + r``, ``r = sqrt(V^2 -
    cross^2)``, ``cross^2 = |c|^2 - along^2``).  Returns ``-inf`` when no heading reaches the direction (the
    current across u is faster than V); a result <= 0 means the current pushes back harder than V.
    """
    rad = speed * speed - current_sq + along * along
    if rad < 0.0:
        return -math.inf
    return along + math.sqrt(rad)
