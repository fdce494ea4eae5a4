"""Library entry point: ``plan(occupancy, start, goal, ...) -> PlanResult``.

Two methods:

* ``"field"`` (default) -- the distance-propagating neural activity field (``services.planner.field``):
  complete and exactly optimal under the ICD's move rules.
* ``"paper"`` -- Zhu & Yang's greedy step rule, eqs. (1)-(3) (``services.planner.paper``): reproduces the
  paper's lengths; can be trapped, and then reports failure.

Invalid input raises :class:`PlanningError` (a ``ValueError``) whose message says what is wrong and how to fix
it.  "No path" is not an error: the result has ``reached=False``, an empty path, ``length=inf`` and a
``reason``.  This module performs no IO.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

METHODS = ("field", "paper")


class PlanningError(ValueError):
    """Invalid planning input; the message says what is wrong and how to fix it."""


@dataclass(frozen=True, slots=True, kw_only=True)
class PlanResult:
    """Outcome of one planning request.

    ``path`` is an N x ndim array of cells from start to goal: integer dtype for grid paths, float64 after
    ``smooth=True`` (waypoints are still cell centres, but fewer of them).  ``length`` is the path's Euclidean
    length [cells] (inf when not reached).  ``planning_ms`` is the wall time of the request [ms].
    """

    reached: bool
    path: np.ndarray
    length: float
    method: str
    planning_ms: float = 0.0
    reason: str | None = None
    expanded: int = field(default=0)

    def __post_init__(self) -> None:
        path = np.asarray(self.path)
        path.setflags(write=False)
        object.__setattr__(self, "path", path)
        if self.reached and len(path) == 0:
            raise ValueError("a reached PlanResult needs a path")
        if not self.reached and (len(path) or math.isfinite(self.length) or not self.reason):
            raise ValueError("an unreached PlanResult has an empty path, infinite length and a reason")


def no_path(ndim: int, method: str, reason: str, planning_ms: float = 0.0) -> PlanResult:
    """The result for "no path exists / none was found"."""
    return PlanResult(
        reached=False,
        path=np.empty((0, ndim), dtype=np.int64),
        length=math.inf,
        method=method,
        planning_ms=planning_ms,
        reason=reason,
    )


def plan(
    occupancy: object,
    start: object,
    goal: object,
    method: str = "field",
    smooth: bool = False,
    k_g: float = 0.5,
    max_steps: int | None = None,
) -> PlanResult:
    """Plan a path from ``start`` to ``goal`` (cell indices) on ``occupancy`` (``occ[x, y(, z)]``, nonzero =
    obstacle).

    ``k_g`` (0 < k_g <= 1) is the transfer-function gain of eq. (2), used by ``method="paper"``;
    ``max_steps`` caps the paper method's steps (default: the number of free cells).  ``smooth=True`` shortens
    the grid path by line-of-sight shortcuts (``services.planner.smooth``).
    """
    from services.planner import field as field_method
    from services.planner import grid, paper
    from services.planner import smooth as smoothing

    t0 = time.perf_counter()
    if method not in METHODS:
        raise PlanningError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    if isinstance(k_g, bool) or not isinstance(k_g, (int, float)) or not (0.0 < float(k_g) <= 1.0):
        raise PlanningError(f"k_g = {k_g!r} is out of range; the paper's eq. (2) needs 0 < k_g <= 1")
    if max_steps is not None and (
        isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1
    ):
        raise PlanningError(f"max_steps = {max_steps!r}; pass a positive integer or None")
    occ = grid.as_occupancy(occupancy)
    s = grid.as_cell(start, occ, "start")
    g = grid.as_cell(goal, occ, "goal")
    if method == "field":
        result = field_method.NeuralField(occ, g).path_from(s)
    else:
        result = paper.paper_plan(occ, s, g, k_g=float(k_g), max_steps=max_steps)
    path, length = result.path, result.length
    if smooth and result.reached:
        path = smoothing.smooth_path(occ, path)
        length = grid.path_length(path)
    ms = (time.perf_counter() - t0) * 1e3
    if not result.reached:
        return no_path(occ.ndim, method, result.reason or "no path", ms)
    return PlanResult(
        reached=True, path=path, length=length, method=method, planning_ms=ms, expanded=result.expanded
    )
