"""Grid geometry shared by every planning method (docs/ICD.md, "Frames and units").

Occupancy grids are boolean arrays indexed ``occ[x, y]`` (2D) or ``occ[x, y, z]`` (3D); True (nonzero) is an
obstacle.  A cell's neighbourhood is its 8 (2D) / 26 (3D) surrounding cells -- the receptive field of a neuron
in Zhu & Yang's network (Figs. 2 and 3).  A move costs its Euclidean length (1, sqrt(2), sqrt(3)) [cells].

**No corner cutting** (ICD): a move a -> b is allowed only if every cell of the axis-aligned box spanned by a
and b is free.  For a neighbour offset ``o`` the box is ``a + s`` for every ``s`` whose components are each
either 0 or ``o_k``; its cells other than ``a`` are themselves neighbour offsets ("sub-offsets" of ``o``), so
the rule is encoded once as a data table: ``BOX_BITS[ndim][m]`` has bit ``k`` set iff offset ``k`` is a
sub-offset of offset ``m``.  Knowing which neighbours of a cell are free (one bit each), move ``m`` is valid
iff ``free_bits & BOX_BITS[m] == BOX_BITS[m]``.  Moves are symmetric (the box of a -> b is the box of
b -> a), so a distance from the goal equals the distance to it.

``OFFSETS16`` / ``NEED16`` are the 2D 16-neighbourhood of the directed costs (docs/planner.md, "Current-aware
costs"): the 8 moves and the 8 of type (1, 2), each allowed iff every cell its segment crosses is free.

This module imports only numpy and the standard library.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from services.planner.result import PlanningError

Cell = tuple[int, ...]


def _offset_table(ndim: int) -> np.ndarray:
    """All nonzero offsets in {-1, 0, 1}^ndim, in lexicographic order (the documented tie order)."""
    rows = [o for o in itertools.product((-1, 0, 1), repeat=ndim) if any(o)]
    return np.array(rows, dtype=np.int64)


#: Neighbour offsets, one row per move; row order is the tie-break order of every method.
OFFSETS: dict[int, np.ndarray] = {2: _offset_table(2), 3: _offset_table(3)}
#: Move cost = Euclidean length of the offset [cells].
COSTS: dict[int, np.ndarray] = {
    n: np.sqrt((o * o).sum(axis=1)).astype(np.float64) for n, o in OFFSETS.items()
}


def _box_bits(offsets: np.ndarray) -> np.ndarray:
    """``bits[m]``: bit k set iff offset k lies in the corner box of move m (component 0 or equal to m's)."""
    bits = np.zeros(len(offsets), dtype=np.int64)
    for m, om in enumerate(offsets):
        for k, ok in enumerate(offsets):
            if all(c == 0 or c == cm for c, cm in zip(ok, om, strict=False)):
                bits[m] |= 1 << k
    return bits


#: Corner-rule table (see module docstring).
BOX_BITS: dict[int, np.ndarray] = {n: _box_bits(o) for n, o in OFFSETS.items()}
#: ``OPPOSITE[m]`` is the index of ``-OFFSETS[m]`` (lexicographic order makes it ``len - 1 - m``).
OPPOSITE: dict[int, np.ndarray] = {n: np.arange(len(o))[::-1].copy() for n, o in OFFSETS.items()}


def _offset_table16() -> np.ndarray:
    """The 16-neighbourhood of 2D (the 8 neighbours and the 8 moves of type (1, 2)), lexicographic order."""
    rows = [o for o in itertools.product(range(-2, 3), repeat=2)
            if any(o) and sorted(abs(c) for c in o) in ([0, 1], [1, 1], [1, 2])]
    return np.array(rows, dtype=np.int64)


def _crossed(o: tuple[int, ...]) -> list[tuple[int, ...]]:
    """The cells other than the origin that the segment from the origin's centre to ``o``'s crosses (its
    corner box for a unit move; for (a, b) with |a| = 1, |b| = 2: (0, b/2), (a, b/2) and (a, b))."""
    if max(abs(c) for c in o) <= 1:
        return [s for s in itertools.product(*[(0, c) if c else (0,) for c in o]) if any(s)]
    half = tuple(int(c / 2) for c in o)  # the unit step along the long axis, 0 along the short one
    return [half, tuple(h if abs(c) == 2 else c for h, c in zip(half, o, strict=True)), o]


#: 16-neighbour moves of 2D (``neighbours=16``, directed costs only): offsets and, per move, the bits (over
#: this table) of the cells the move's segment crosses, which must all be free (no corner cutting).
OFFSETS16: np.ndarray = _offset_table16()
NEED16: np.ndarray = np.array(
    [sum(1 << k for k, ok in enumerate(OFFSETS16.tolist()) if tuple(ok) in _crossed(tuple(om)))
     for om in OFFSETS16.tolist()], dtype=np.int64)


def octile(a: Cell | np.ndarray, b: Cell | np.ndarray) -> float:
    """Shortest distance between two cells on an empty grid with these moves [cells].

    2D: ``max + (sqrt2 - 1) min``; 3D with sorted differences d1 >= d2 >= d3:
    ``d1 + (sqrt2 - 1) d2 + (sqrt3 - sqrt2) d3``.  A consistent heuristic for every map.
    """
    d = sorted((abs(int(p) - int(q)) for p, q in zip(a, b, strict=False)), reverse=True)
    if len(d) == 2:
        return (d[0] - d[1]) + math.sqrt(2.0) * d[1]
    return (d[0] - d[1]) + math.sqrt(2.0) * (d[1] - d[2]) + math.sqrt(3.0) * d[2]


def as_occupancy(occupancy: object) -> np.ndarray:
    """Validate an occupancy grid and return it as a C-contiguous bool array (True = obstacle), a new one."""
    if type(occupancy) is np.ndarray and occupancy.dtype == bool and occupancy.ndim in (2, 3) \
            and occupancy.size:  # the common case, without the general checks below
        return np.array(occupancy, order="C")
    try:
        arr = np.asarray(occupancy)
    except Exception as exc:
        raise PlanningError(f"occupancy is not an array ({exc}); pass a 2D or 3D numpy array") from None
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise PlanningError(
            f"occupancy has dtype {arr.dtype}; pass a bool or integer array (nonzero = obstacle)"
        )
    if arr.ndim not in (2, 3):
        raise PlanningError(
            f"occupancy has {arr.ndim} dimensions; pass a 2D occ[x, y] or 3D occ[x, y, z] grid"
        )
    if arr.size == 0:
        raise PlanningError(f"occupancy has shape {arr.shape}; every axis needs at least one cell")
    if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
        raise PlanningError("occupancy contains NaN or infinity; use 0 for free and 1 for obstacle")
    return np.ascontiguousarray(arr != 0)


def as_index(value: object, shape: tuple[int, ...], name: str) -> Cell:
    """Validate a cell coordinate against a map's shape: right length, integer-valued, finite, inside."""
    ndim = len(shape)
    if type(value) is tuple and len(value) == ndim and all(type(v) is int for v in value):
        cell: Cell = value  # the common case: a tuple of ints
    else:
        try:
            coords = [float(v) for v in value]  # type: ignore[attr-defined]
        except (TypeError, ValueError):
            raise PlanningError(
                f"{name} {value!r} is not a sequence of numbers; pass integer cell indices"
            ) from None
        if len(coords) != ndim:
            raise PlanningError(
                f"{name} has {len(coords)} coordinates but the map is {ndim}D; pass {ndim} cell indices"
            )
        if not all(math.isfinite(c) and c == int(c) for c in coords):
            raise PlanningError(f"{name} {tuple(coords)} must be finite integer cell indices")
        cell = tuple(int(c) for c in coords)
    for c, s in zip(cell, shape, strict=True):
        if not 0 <= c < s:
            raise PlanningError(
                f"{name} {cell} is outside the map of shape {shape}; indices run from 0 to shape-1"
            )
    return cell


def as_cell(value: object, occ: np.ndarray, name: str) -> Cell:
    """Validate a cell coordinate against a map: right length, integer-valued, finite, inside, free."""
    cell = as_index(value, occ.shape, name)
    if occ[cell]:
        raise PlanningError(f"{name} {cell} is inside an obstacle; choose a free cell")
    return cell


def move_valid(occ: np.ndarray, a: Cell, b: Cell) -> bool:
    """True iff a -> b is a neighbour move inside the map whose whole corner box is free (ICD move rule)."""
    if a == b or any(abs(p - q) > 1 for p, q in zip(a, b, strict=False)):
        return False
    lo = [min(p, q) for p, q in zip(a, b, strict=False)]
    hi = [max(p, q) for p, q in zip(a, b, strict=False)]
    if any(v < 0 for v in lo) or any(h >= s for h, s in zip(hi, occ.shape, strict=False)):
        return False
    box = occ[tuple(slice(low, high + 1) for low, high in zip(lo, hi, strict=False))]
    return not bool(box.any())


def neighbours(occ: np.ndarray, cell: Cell) -> list[tuple[Cell, float]]:
    """Valid moves from ``cell`` in offset-table order: ``[(neighbour, cost [cells]), ...]``."""
    ndim = occ.ndim
    out = []
    for o, c in zip(OFFSETS[ndim], COSTS[ndim], strict=False):
        nb = tuple(int(p + d) for p, d in zip(cell, o, strict=False))
        if move_valid(occ, cell, nb):
            out.append((nb, float(c)))
    return out


def valid_move_masks(occ: np.ndarray) -> np.ndarray:
    """``valid[m, *cell]`` is True iff move m from ``cell`` is allowed (vectorised numpy)."""
    ndim = occ.ndim
    free = np.pad(~occ, 1, constant_values=False)
    inner = tuple(slice(1, 1 + s) for s in occ.shape)
    valid = np.empty((len(OFFSETS[ndim]),) + occ.shape, dtype=bool)
    for m, _om in enumerate(OFFSETS[ndim]):
        ok = free[inner].copy()
        for k, ok_off in enumerate(OFFSETS[ndim]):
            if BOX_BITS[ndim][m] >> k & 1:
                ok &= free[tuple(slice(1 + d, 1 + d + s) for d, s in zip(ok_off, occ.shape, strict=False))]
        valid[m] = ok
    return valid


def path_length(path: np.ndarray) -> float:
    """Sum of the Euclidean lengths of a path's segments [cells]; 0 for a single cell, inf for none."""
    if len(path) == 0:
        return math.inf
    steps = np.diff(np.asarray(path, dtype=np.float64), axis=0)
    return math.fsum(float(v) for v in np.sqrt((steps * steps).sum(axis=1)))


@dataclass(frozen=True, slots=True)
class Grid:
    """A validated occupancy grid with its move model (offsets, costs, corner rule)."""

    occupancy: np.ndarray

    def __post_init__(self) -> None:
        occ = as_occupancy(self.occupancy)
        occ.setflags(write=False)
        object.__setattr__(self, "occupancy", occ)

    @property
    def ndim(self) -> int:
        return int(self.occupancy.ndim)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(int(s) for s in self.occupancy.shape)

    @property
    def offsets(self) -> np.ndarray:
        return OFFSETS[self.ndim]

    @property
    def costs(self) -> np.ndarray:
        return COSTS[self.ndim]

    def in_bounds(self, cell: Cell) -> bool:
        return len(cell) == self.ndim and all(0 <= c < s for c, s in zip(cell, self.shape, strict=False))

    def is_free(self, cell: Cell) -> bool:
        return self.in_bounds(cell) and not bool(self.occupancy[cell])

    def move_valid(self, a: Cell, b: Cell) -> bool:
        return move_valid(self.occupancy, a, b)

    def neighbours(self, cell: Cell) -> list[tuple[Cell, float]]:
        return neighbours(self.occupancy, cell)

    def cell(self, value: object, name: str = "cell") -> Cell:
        return as_cell(value, self.occupancy, name)
