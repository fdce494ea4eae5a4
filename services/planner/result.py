"""The planning result and error types, shared by every planning method (a leaf module: numpy only).

Invalid input raises :class:`PlanningError` (a ``ValueError``) whose message says what is wrong and how to fix
it.  "No path" is not an error: the result has ``reached=False``, an empty path, ``length=inf`` and a
``reason`` (:func:`no_path`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


class PlanningError(ValueError):
    """Invalid planning input; the message says what is wrong and how to fix it."""


@dataclass(frozen=True, slots=True, kw_only=True)
class PlanResult:
    """Outcome of one planning request.

    ``path`` is an N x ndim array of cells from start to goal: integer dtype for grid paths, float64 after
    ``smooth=True`` (waypoints are still cell centres, but fewer of them).  ``length`` is the path's Euclidean
    length [cells] (inf when not reached).  ``planning_ms`` is the time the request took [ms], measured with
    the clock the caller passed to :func:`services.planner.api.plan` (0 without one: the planning methods
    themselves never read a clock).  ``cost`` is the planning cost (``distance`` / ``time`` / ``energy``,
    services/planner/costs.py) and ``total`` the path's total cost in its unit (time [s], energy [m^3/s^2];
    for ``distance`` the length [cells]; inf when not reached).
    """

    reached: bool
    path: np.ndarray
    length: float
    method: str
    planning_ms: float = 0.0
    reason: str | None = None
    expanded: int = field(default=0)
    cost: str = "distance"
    total: float = math.nan

    def __post_init__(self) -> None:
        if math.isnan(self.total):
            object.__setattr__(self, "total", self.length if self.cost == "distance" else math.inf)
        path = np.asarray(self.path)
        path.setflags(write=False)
        object.__setattr__(self, "path", path)
        if self.reached and len(path) == 0:
            raise ValueError("a reached PlanResult needs a path")
        if not self.reached and (len(path) or math.isfinite(self.length) or not self.reason):
            raise ValueError("an unreached PlanResult has an empty path, infinite length and a reason")


def no_path(ndim: int, method: str, reason: str, planning_ms: float = 0.0, cost: str = "distance"
            ) -> PlanResult:
    """The result for "no path exists / none was found"."""
    return PlanResult(
        cost=cost,
        reached=False,
        path=np.empty((0, ndim), dtype=np.int64),
        length=math.inf,
        method=method,
        planning_ms=planning_ms,
        reason=reason,
    )
