"""Directed move costs of the neural field: ``cost = "distance" | "time" | "energy"`` (numpy + stdlib only).

``distance`` is the ICD's move length (the field's historical cost; it never goes through this module's
arrays).  ``time`` and ``energy`` depend on the water current c [m/s] and the planning speed V [m/s] through
the water, so the move i -> j and its reverse j -> i cost differently:

* the current at a move is the **average of its two end cells'** current (for a current linear in space this
  is exactly the value at the move's midpoint);
* ``g``, the largest over-ground speed along the move's unit direction u, is the crab law
  :func:`services.geometry.crab_ground_speed` (``g = c.u + sqrt(V^2 - |c|^2 + (c.u)^2)``, the law of the
  controller's ``compensation.Feasibility``); a move with no real positive g is **not allowed** (infinite
  cost);
* ``time``: ``d / g`` [s] with d the move's length [m];
* ``energy``: the drag-energy proxy ``|w|^3 d / s`` [m^3/s^2] (drag power ~ |w|^3, times the duration d / s),
  where the vehicle makes good the over-ground speed s the controller commands -- the planning speed V when
  reachable, else the nearest reachable speed (``compensation.Feasibility.scale``) -- and w = s u - c is its
  velocity through the water.

The current is uniform (a vector of ndim components) or a field sampled on the grid (shape ``grid + (ndim,)``,
component k along grid axis k).  Details, the heuristics and the choices: docs/planner.md, "Current-aware
costs".
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from protocol.messages import PLAN_COSTS
from services.geometry import crab_ground_speed
from services.planner.result import PlanningError

#: The planning costs, in the order the ICD lists them (``distance`` is the default): Goal.cost's choices.
COST_KINDS = PLAN_COSTS
#: Kernel codes of the directed costs.
MODE_TIME = 0
MODE_ENERGY = 1


@dataclass(frozen=True, slots=True, kw_only=True)
class CostModel:
    """A validated directed cost: ``kind`` (``time`` / ``energy``), ``speed`` V [m/s], ``cell_size`` [m],
    ``current`` (read-only float64: shape (ndim,) when ``uniform``, else grid + (ndim,)) [m/s] and its
    largest magnitude ``max_current`` [m/s]."""

    kind: str
    speed: float
    cell_size: float
    current: NDArray[np.float64]
    uniform: bool
    max_current: float

    @property
    def mode(self) -> int:
        return MODE_TIME if self.kind == "time" else MODE_ENERGY

def check_kind(cost: object) -> str:
    """``cost`` if it is one of :data:`COST_KINDS`, else a :class:`PlanningError` naming them."""
    if not isinstance(cost, str) or cost not in COST_KINDS:
        raise PlanningError(f"unknown cost {cost!r}; use one of {', '.join(COST_KINDS)}")
    return cost


def _positive(name: str, value: object, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or not math.isfinite(float(value)) or float(value) <= 0.0:
        raise PlanningError(f"{name} must be a finite number > 0 [{unit}], got {value!r}")
    return float(value)


def cost_model(cost: str, shape: tuple[int, ...], *, speed: object, current: object,
               cell_size: object = 1.0) -> CostModel:
    """Validate a directed cost for a grid of ``shape``; raises :class:`PlanningError` on bad input."""
    kind = check_kind(cost)
    if kind == "distance":
        raise PlanningError("cost 'distance' has no current model; it is the field's move length")
    ndim = len(shape)
    v = _positive("speed", speed, "m/s")
    cs = _positive("cell_size", cell_size, "m")
    if current is None:
        current = np.zeros(ndim)
    try:
        cur = np.array(current, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PlanningError(f"current is not an array of numbers ({exc})") from None
    if cur.shape == (ndim,):
        uniform = True
    elif cur.shape == tuple(shape) + (ndim,):
        uniform = False
    else:
        raise PlanningError(
            f"current has shape {cur.shape}; pass a vector of {ndim} components [m/s] or a field of shape "
            f"{tuple(shape) + (ndim,)} (grid + ({ndim},))")
    if not np.all(np.isfinite(cur)):
        raise PlanningError("current has non-finite values (NaN or inf); every component must be finite")
    cur.setflags(write=False)
    sq = cur[..., 0] * cur[..., 0]  # |c|^2 component by component: a reduction over the last axis is slow
    for k in range(1, ndim):
        sq += cur[..., k] * cur[..., k]
    cmax = math.sqrt(float(sq.max()))  # sqrt is monotone: the largest |c| is sqrt of the largest |c|^2
    return CostModel(kind=kind, speed=v, cell_size=cs, current=cur, uniform=uniform, max_current=cmax)


def padded_current(model: CostModel, pad: int = 1) -> NDArray[np.float64]:
    """The current as the kernels read it: (1, 3) when uniform, else one row per cell of the grid padded by
    ``pad`` cells on every side (flat C order), components (x, y, z) with z = 0 in 2D."""
    cur = model.current
    ndim = cur.shape[-1]
    if model.uniform:
        out = np.zeros((1, 3), dtype=np.float64)
        out[0, :ndim] = cur
        return out
    pshape = tuple(s + 2 * pad for s in cur.shape[:-1])
    out = np.zeros(pshape + (3,), dtype=np.float64)
    out[tuple(slice(pad, pad + s) for s in cur.shape[:-1])][..., :ndim] = cur
    return out.reshape(-1, 3)


def move_tables(model: CostModel, offsets: NDArray[np.int64]
                ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per move of the offset table (``grid.OFFSETS[ndim]`` or ``grid.OFFSETS16``): the unit direction
    (nm, 3) and the length [m] (nm,)."""
    ndim = offsets.shape[1]
    off = offsets.astype(np.float64)
    norm = np.sqrt((off * off).sum(axis=1))
    unit = np.zeros((len(off), 3), dtype=np.float64)
    unit[:, :ndim] = off / norm[:, None]
    return unit, norm * model.cell_size


def move_cost(kind: str, speed: float, length: float, unit: tuple[float, ...],
              current: tuple[float, ...]) -> float:
    """Cost of one move of ``length`` [m] along ``unit`` in the move's ``current`` [m/s] (math only; the
    kernels compute the same with the same :func:`crab_ground_speed`); ``math.inf`` if not allowed."""
    along = sum(c * u for c, u in zip(current, unit, strict=True))
    csq = sum(c * c for c in current)
    g = crab_ground_speed(along, csq, speed)
    if not g > 0.0:
        return math.inf
    if kind == "time":
        return length / g
    s = min(max(speed, 2.0 * along - g), g)  # along - r = 2 along - g: the slowest reachable speed
    w2 = sum((s * u - c) ** 2 for c, u in zip(current, unit, strict=True))
    return w2 * math.sqrt(w2) * length / s


def path_cost(model: CostModel, path: object) -> float:
    """Total directed cost of a grid path (consecutive cells are neighbour moves); ``math.inf`` if a move
    is not allowed.  Uses the same end-average current as the field."""
    p = np.asarray(path, dtype=np.int64)
    ndim = p.shape[1]
    total = 0.0
    for a, b in zip(p[:-1], p[1:], strict=True):
        o = b - a
        if not (np.abs(o).max() == 1 or sorted(np.abs(o).tolist()) == [1, 2]):
            raise PlanningError(f"path step {tuple(a)} -> {tuple(b)} is not a neighbour move")
        if model.uniform:
            c = model.current
        else:
            c = 0.5 * (model.current[tuple(a)] + model.current[tuple(b)])
        n = math.sqrt(float((o * o).sum()))
        unit = tuple(float(x) / n for x in o)
        total += move_cost(model.kind, model.speed, n * model.cell_size, unit,
                           tuple(float(x) for x in c[:ndim]))
    return total


def along_bounds(model: CostModel, offsets: NDArray[np.int64]) -> NDArray[np.float64]:
    """Per move m of the offset table: ``A_m = max over every cell i of c_i . u_m`` [m/s] (u_m the move's
    unit direction), the largest current along m.  A move's current is the mean of its two end cells', and
    ``c . u`` is linear, so every move of direction m has ``cbar . u_m <= A_m`` (the compiled kernel
    ``along_max`` computes the same on large maps)."""
    ndim = offsets.shape[1]
    cur = model.current.reshape(-1, ndim)
    unit, _ = move_tables(model, offsets)
    return np.array([float((cur @ u[:ndim]).max()) for u in unit])


def move_costs(model: CostModel, offsets: NDArray[np.int64],
               along: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Per move of the offset table: its cost in a uniform current, or (a current field) a lower bound over
    every move of that direction: time ``d / (V + A_m)`` (``along``, else :func:`along_bounds`; inf when
    ``V + A_m <= 0``: no such move has a positive over-ground speed), energy 0.

    Why it bounds: the crab law is ``g = a + sqrt(V^2 - |c|^2 + a^2)`` with ``a = c . u``, and
    ``|c|^2 >= a^2``, so ``g <= a + V <= A_m + V`` for the mean current c of any move of direction m.  (A
    bound from the per-cell g would not do: g is concave in c, so a mean current can beat both ends'.)"""
    ndim = offsets.shape[1]
    unit, step = move_tables(model, offsets)
    if not model.uniform:
        if model.kind == "time":
            den = model.speed + (along_bounds(model, offsets) if along is None else along)
            return np.where(den > 0.0, step / np.where(den > 0.0, den, 1.0), math.inf)
        return np.zeros(len(step))
    c = tuple(float(x) for x in model.current)
    return np.array([move_cost(model.kind, model.speed, float(d), tuple(float(x) for x in u[:ndim]), c)
                     for u, d in zip(unit, step, strict=True)])


def heuristic_planes(model: CostModel, offsets: NDArray[np.int64],
                     along: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """The search heuristic as K linear lower bounds (K x 3, [cost per cell of displacement]):
    ``h(x) = max(0, max_k lambda_k . x)`` for a displacement x [cells] from the search target.

    Every ``lambda`` satisfies ``lambda . o_m <= w_m`` for each move m (offset o_m, cost w_m from
    :func:`move_costs`), so along any path ``lambda . x <= sum of the move costs``: h is admissible, and
    ``h(a) <= w(b -> a) + h(b)`` (consistent).  The planes kept are those through ndim moves whose costs
    they meet exactly -- the facets of the convex hull of ``o_m / w_m`` -- so h is the cheapest cost over the
    empty grid (in zero current the octile distance / V, in a uniform current the cost of the best pair /
    triple of moves; in a current field that of the per-direction bounds, ``along`` the largest current
    along each move if the caller has it).  Energy in a current field has no useful bound (K = 0).
    """
    ndim = offsets.shape[1]
    w = move_costs(model, offsets, along)
    off = offsets.astype(np.float64)
    ok = np.isfinite(w) & (w > 0.0)
    idx = np.flatnonzero(ok)
    if len(idx) < ndim:
        return np.zeros((0, 3))
    combos = np.array(list(itertools.combinations(idx.tolist(), ndim)), dtype=np.int64)
    mats = off[combos]  # (P, ndim, ndim): rows are the moves' offsets
    dets = np.linalg.det(mats)
    keep = np.abs(dets) > 1e-9
    lam = np.linalg.solve(mats[keep], w[combos[keep]][..., None])[..., 0]  # lambda . o = w on the combo
    fin = np.isfinite(w)  # every allowed move bounds lambda, also a free one (w = 0)
    fin_off, fin_w = off[fin], w[fin]
    support = np.all(lam @ fin_off.T <= fin_w * (1.0 + 1e-9) + 1e-12, axis=1)
    lam = np.unique(np.round(lam[support], 12), axis=0) * (1.0 - 1e-9)  # shrink: rounding stays admissible
    out = np.zeros((len(lam), 3))
    out[:, :ndim] = lam
    return out



def field_on_grid(values: object, origin: object, spacing: object, shape: tuple[int, ...],
                  grid_origin: object, cell_size: float) -> NDArray[np.float64]:
    """A current field given on its own regular grid resampled onto a map's cell centres (multilinear).

    ``values`` has shape ``nodes + (ndim,)`` [m/s], node n at ``origin + n * spacing`` [m]; the map has
    ``shape`` cells, cell c centred at ``grid_origin + c * cell_size`` [m]. Returns ``shape + (ndim,)``
    (float64). Raises :class:`PlanningError` when the dimensions differ or the field's nodes do not cover
    every cell centre (the map's extent and the field's, axis by axis, in the message)."""
    v = np.asarray(values, dtype=np.float64)
    ndim = len(shape)
    if v.ndim != ndim + 1 or v.shape[-1] != ndim:
        raise PlanningError(f"the field is {v.ndim - 1}D with {v.shape[-1]} components, the map {ndim}D; "
                            f"send a {ndim}D field")
    o = np.asarray(origin, dtype=np.float64)
    sp = np.asarray(spacing, dtype=np.float64)
    g0 = np.asarray(grid_origin, dtype=np.float64)
    axes: list[tuple[NDArray[np.int64], NDArray[np.float64]]] = []
    for k in range(ndim):
        centres = g0[k] + np.arange(shape[k]) * cell_size
        f = (centres - o[k]) / sp[k]  # fractional node coordinate of each cell centre
        top = v.shape[k] - 1
        lo, hi = float(centres[0]), float(centres[-1])
        if f[0] < -1e-6 or f[-1] > top + 1e-6:
            raise PlanningError(
                f"the field does not cover the map: along axis {k} the map's cell centres span "
                f"[{lo:g}, {hi:g}] m, the field's nodes [{o[k]:g}, {o[k] + top * sp[k]:g}] m")
        f = np.clip(f, 0.0, float(top))
        i0 = np.minimum(np.floor(f).astype(np.int64), top - 1)
        axes.append((i0, f - i0))
    out = v
    for k, (i0, a) in enumerate(axes):  # separable: linear along one axis at a time
        shp = [1] * (ndim + 1)
        shp[k] = len(a)
        w = a.reshape(shp)
        below, above = np.take(out, i0, axis=k), np.take(out, i0 + 1, axis=k)
        above -= below
        above *= w
        below += above  # below + w (above - below)
        out = below
    return np.ascontiguousarray(out)
