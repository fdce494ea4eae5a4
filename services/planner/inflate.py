"""Configuration space: the occupancy grid inflated by the vehicle's radius plus a clearance.

The planner plans for the centre of a vehicle whose hull is a disc (2D) or ball (3D) of radius
``radius`` [m], kept ``clearance`` [m] farther still from every obstacle: a cell is blocked in
configuration space when a disc/ball of ``R = (radius + clearance) / cell_size`` cells centred at
the cell's centre overlaps an obstacle cell (a closed unit square/cube), i.e. when the Euclidean
distance from the centre to that square is ``< R`` -- the simulator's hull rule
(``sim.physics.ObstacleMap``), exact on the cell centres, not a chamfer or box approximation.
Outside the map counts as an obstacle (as in the simulator), so the border is inflated too.
``R = 0`` is the identity. Pure: numpy and the standard library, no clock.
docs/planner.md, "The vehicle's size", has the rules for the goal and start cells and the cost
measurements.
"""

from __future__ import annotations

import math

import numpy as np

#: a change of more cells than this is re-inflated over one bounding box, not cell by cell
_PER_CELL = 64


def radius_cells(radius: float, clearance: float, cell_size: float) -> float:
    """``(radius + clearance) / cell_size``, checked: :class:`ValueError` names the bad number."""
    for name, v in (("radius", radius), ("clearance", clearance)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"{name} must be a finite number of metres >= 0, got {v!r}")
    if isinstance(cell_size, bool) or not (math.isfinite(cell_size) and cell_size > 0.0):
        raise ValueError(f"cell_size must be a positive number of metres, got {cell_size!r}")
    return (float(radius) + float(clearance)) / float(cell_size)


def _gap(k: int) -> float:
    """Distance along one axis from a cell centre to the unit square ``k`` cells away."""
    return max(abs(k) - 0.5, 0.0)


def half_widths(r: float, ndim: int) -> dict[tuple[int, ...], int]:
    """The structuring element as rows along axis 0: for each offset ``(d1[, d2])`` of the other
    axes, the largest ``w`` such that offsets ``(-w..w, d1[, d2])`` are within ``r`` (rows with none
    are left out). ``r = 0`` gives no row."""
    if not (math.isfinite(r) and r >= 0.0):
        raise ValueError(f"the inflation radius must be a finite number of cells >= 0, got {r!r}")
    if ndim not in (2, 3):
        raise ValueError(f"the map must be 2D or 3D, got {ndim}D")
    n = math.ceil(r) + 1
    rows: dict[tuple[int, ...], int] = {}
    rr = r * r
    for rest in np.ndindex(*((2 * n + 1,) * (ndim - 1))):
        d = tuple(int(x) - n for x in rest)
        base = sum(_gap(k) ** 2 for k in d)
        if not base < rr:
            continue
        w = 0
        while base + _gap(w + 1) ** 2 < rr:
            w += 1
        rows[d] = w
    return rows


def element(r: float, ndim: int) -> np.ndarray:
    """The offsets (one per row, ``ndim`` columns) whose cell a hull of ``r`` cells at the origin
    cell's centre overlaps (empty for ``r = 0``)."""
    out = [(x, *d) for d, w in half_widths(r, ndim).items() for x in range(-w, w + 1)]
    return np.asarray(out, dtype=np.int64).reshape(len(out), ndim)


def _dilate_rows(a: np.ndarray, w: int) -> np.ndarray:
    """``a`` dilated by ``-w..w`` cells along axis 0 (outside ``a`` is free)."""
    if w == 0:
        return a.copy()
    c = np.cumsum(a, axis=0, dtype=np.int64)
    pad = np.zeros((1, *a.shape[1:]), dtype=np.int64)
    c = np.concatenate([pad, c], axis=0)
    n = a.shape[0]
    hi = np.minimum(np.arange(n) + w + 1, n)
    lo = np.maximum(np.arange(n) - w, 0)
    return np.asarray((c[hi] - c[lo]) > 0)


def _dilate(a: np.ndarray, rows: dict[tuple[int, ...], int]) -> np.ndarray:
    """``a`` dilated by the element ``rows`` (outside ``a`` is free), separably: one running window
    along axis 0 per distinct half-width, shifted along the other axes."""
    out = a.copy()
    by_w: dict[int, np.ndarray] = {}
    for d, w in rows.items():
        if w not in by_w:
            by_w[w] = _dilate_rows(a, w)
        src = by_w[w]
        dst_sl: list[slice] = [slice(None)]
        src_sl: list[slice] = [slice(None)]
        for k, n in zip(d, a.shape[1:], strict=True):
            if abs(k) >= n:
                break
            dst_sl.append(slice(max(k, 0), n + min(k, 0)))
            src_sl.append(slice(max(-k, 0), n - max(k, 0)))
        else:
            out[tuple(dst_sl)] |= src[tuple(src_sl)]
    return out


def inflate(occupancy: np.ndarray, r: float, *, border: bool = True) -> np.ndarray:
    """The configuration-space grid of ``occupancy`` (True = obstacle) for a hull of ``r`` cells
    (module docstring); ``border``: outside the map is an obstacle. A new bool array; the input is
    not changed. :class:`ValueError` for a map that is not a non-empty 2D/3D array or a bad ``r``."""
    occ = _as_grid(occupancy)
    rows = half_widths(r, occ.ndim)
    if not rows:
        return occ.copy()
    p = math.ceil(r) + 1
    padded = np.pad(occ, p, constant_values=border)
    return _dilate(padded, rows)[tuple(slice(p, p + n) for n in occ.shape)]


def _as_grid(occupancy: np.ndarray) -> np.ndarray:
    occ = np.asarray(occupancy)
    if occ.ndim not in (2, 3) or occ.size == 0:
        raise ValueError(f"the map must be a non-empty 2D or 3D grid, got shape {occ.shape}")
    if occ.dtype != bool:
        if not np.issubdtype(occ.dtype, np.number) or not np.all(np.isfinite(occ)):
            raise ValueError("the map's cells must be booleans or finite numbers (nonzero = obstacle)")
        occ = occ != 0
    return occ


class Inflation:
    """The map as received (``raw``) and its configuration space (``grid``), kept in step under
    map updates: :meth:`update` changes ``raw`` and re-inflates only the neighbourhood of the
    changed cells (``ceil(r) + 1`` cells around each), returning the configuration-space cells that
    changed. ``grid`` is updated in place (the planner's field is built on it)."""

    def __init__(self, occupancy: np.ndarray, r: float, *, border: bool = True) -> None:
        occ = _as_grid(occupancy)
        self.r = float(r)
        self.rows = half_widths(self.r, occ.ndim)
        self.border = border
        self.pad = math.ceil(self.r) + 1
        self._raw = np.pad(occ, self.pad, constant_values=border)  # raw map with its border ring
        self.grid = _dilate(self._raw, self.rows)[self._inner()] if self.rows else occ.copy()

    def _inner(self) -> tuple[slice, ...]:
        p = self.pad
        return tuple(slice(p, p + n) for n in self.shape)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(n - 2 * self.pad for n in self._raw.shape)

    @property
    def raw(self) -> np.ndarray:
        """The map as received (a view: do not write to it, use :meth:`update`)."""
        return self._raw[self._inner()]

    def why_blocked(self, cell: tuple[int, ...]) -> tuple[int, ...] | None:
        """For a cell blocked only by the inflation: the nearest obstacle cell it is blocked by
        (a cell index, possibly outside the map: the border); None for a free or obstacle cell."""
        if not self.grid[cell] or self.raw[cell]:
            return None
        best: tuple[float, tuple[int, ...]] | None = None
        for off in element(self.r, len(cell)):
            o = tuple(int(c + d) for c, d in zip(cell, off, strict=True))
            if self._raw[tuple(x + self.pad for x in o)]:
                dist = math.hypot(*(_gap(int(d)) for d in off))
                if best is None or dist < best[0]:
                    best = (dist, o)
        return None if best is None else best[1]

    def update(self, changes: dict[tuple[int, ...], bool]) -> tuple[list[tuple[int, ...]], list[bool]]:
        """Apply ``changes`` (cell -> obstacle?) to the raw map; the configuration-space cells that
        changed and their new values (for ``NeuralField.update``). Cells must lie inside the map."""
        shape = self.shape
        if not changes:
            return [], []
        for c in changes:  # every cell checked before anything changes
            if len(c) != len(shape):
                raise ValueError(f"cell {list(c)} is outside the map {list(shape)}")
        pts = np.asarray(list(changes), dtype=np.int64).reshape(len(changes), len(shape))
        outside = np.flatnonzero(np.any((pts < 0) | (pts >= np.asarray(shape)), axis=1))
        if len(outside):
            raise ValueError(f"cell {pts[outside[0]].tolist()} is outside the map {list(shape)}")
        vals = np.fromiter((bool(b) for b in changes.values()), dtype=bool, count=len(changes))
        raw = self.raw
        keep = raw[tuple(pts.T)] != vals
        pts, vals = pts[keep], vals[keep]
        if not len(pts):
            return [], []
        raw[tuple(pts.T)] = vals
        if not self.rows:
            self.grid[tuple(pts.T)] = vals
            return [tuple(c) for c in pts.tolist()], vals.tolist()
        boxes = ([(p, p + 1) for p in pts] if len(pts) <= _PER_CELL
                 else [(pts.min(axis=0), pts.max(axis=0) + 1)])
        out_cells: list[tuple[int, ...]] = []
        out_vals: list[bool] = []
        for lo, hi in boxes:
            a = np.maximum(np.asarray(lo) - self.pad, 0)
            b = np.minimum(np.asarray(hi) + self.pad, np.asarray(shape))
            # the window [a, b) of the map needs the raw cells up to pad farther: in the padded raw
            # array those start at a (its offset is pad)
            src = self._raw[tuple(slice(int(x), int(y) + 2 * self.pad) for x, y in zip(a, b, strict=True))]
            new = _dilate(src, self.rows)[tuple(slice(self.pad, self.pad + int(y - x))
                                                for x, y in zip(a, b, strict=True))]
            win = tuple(slice(int(x), int(y)) for x, y in zip(a, b, strict=True))
            old = self.grid[win]
            diff = np.argwhere(new != old)
            if len(diff):  # windows are done one after the other: a cell is reported once
                out_vals += new[tuple(diff.T)].tolist()
                out_cells += [tuple(c) for c in (diff + a).tolist()]
                old[...] = new
        return out_cells, out_vals
