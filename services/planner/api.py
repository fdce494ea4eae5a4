"""Library entry point: ``plan(occupancy, start, goal, ...) -> PlanResult``.

Two methods:

* ``"field"`` (default) -- the distance-propagating neural activity field (``services.planner.field``):
  complete and exactly optimal under the ICD's move rules.
* ``"paper"`` -- Zhu & Yang's greedy step rule, eqs. (1)-(3) (``services.planner.paper``): reproduces the
  paper's lengths; can be trapped, and then reports failure.

Invalid input raises :class:`PlanningError` (a ``ValueError``) whose message says what is wrong and how to fix
it.  "No path" is not an error: the result has ``reached=False``, an empty path, ``length=inf`` and a
``reason``.  This module performs no IO and reads no clock: pass ``clock`` (e.g. ``time.perf_counter``) to
get ``planning_ms``.  The result and error types live in ``services.planner.result``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from services.planner.result import PlanningError, PlanResult, no_path

if TYPE_CHECKING:
    from services.planner.field import BufferPool

METHODS = ("field", "paper")

__all__ = ["METHODS", "PlanResult", "PlanningError", "no_path", "plan"]


def plan(
    occupancy: object,
    start: object,
    goal: object,
    method: str = "field",
    smooth: bool = False,
    k_g: float = 0.5,
    max_steps: int | None = None,
    *,
    clock: Callable[[], float] | None = None,
    pool: BufferPool | None = None,
    cost: str = "distance",
    speed: object = None,
    current: object = None,
    cell_size: object = 1.0,
    neighbours: int | None = None,
    compile_above: int | None = None,
) -> PlanResult:
    """Plan a path from ``start`` to ``goal`` (cell indices) on ``occupancy`` (``occ[x, y(, z)]``, nonzero =
    obstacle).

    ``k_g`` (0 < k_g <= 1) is the transfer-function gain of eq. (2), used by ``method="paper"``;
    ``max_steps`` caps the paper method's steps (default: the number of free cells).  ``smooth=True`` shortens
    the grid path by line-of-sight shortcuts (``services.planner.smooth``).  ``clock`` [s] times the request
    (``planning_ms``; 0 without it); ``pool`` lends the field its solver buffers (``field.BufferPool``).
    ``cost`` is ``distance`` (the move length), ``time`` or ``energy`` (method ``field`` only; these need
    ``speed`` V [m/s] through the water, the water ``current`` [m/s], uniform or per cell, and ``cell_size``
    [m]; services/planner/costs.py); ``neighbours=16`` adds the (1, 2)-type moves in 2D for them.  Smoothing
    keeps a directed plan's ``total`` of the grid path.  ``compile_above`` [cells]: a larger map runs the
    field's numba-compiled kernels, a smaller one the plain ones (services/planner/kernels.py).
    """
    from services.planner import costs, grid, paper
    from services.planner import smooth as smoothing

    t0 = clock() if clock is not None else 0.0
    if method not in METHODS:
        raise PlanningError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    if isinstance(k_g, bool) or not isinstance(k_g, (int, float)) or not (0.0 < float(k_g) <= 1.0):
        raise PlanningError(f"k_g = {k_g!r} is out of range; the paper's eq. (2) needs 0 < k_g <= 1")
    if max_steps is not None and (
        isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1
    ):
        raise PlanningError(f"max_steps = {max_steps!r}; pass a positive integer or None")
    costs.check_kind(cost)
    if cost != "distance" and method != "field":
        raise PlanningError(f"cost {cost!r} needs method 'field'; method {method!r} plans distance only")
    occ = grid.as_occupancy(occupancy)
    s = grid.as_cell(start, occ, "start")
    g = grid.as_cell(goal, occ, "goal")
    if method == "field":
        from services.planner import field as field_method

        result = field_method.NeuralField(occ, g, pool=pool, cost=cost, speed=speed, current=current,
                                          cell_size=cell_size, neighbours=neighbours,
                                          compile_above=compile_above).path_from(s)
    else:
        result = paper.paper_plan(occ, s, g, k_g=float(k_g), max_steps=max_steps)
    path, length = result.path, result.length
    if smooth and result.reached:
        path = smoothing.smooth_path(occ, path)
        length = grid.path_length(path)
    ms = (clock() - t0) * 1e3 if clock is not None else 0.0
    if not result.reached:
        return no_path(occ.ndim, method, result.reason or "no path", ms, cost=cost)
    total = length if cost == "distance" else result.total
    return PlanResult(
        reached=True, path=path, length=length, method=method, planning_ms=ms, expanded=result.expanded,
        cost=cost, total=total,
    )
