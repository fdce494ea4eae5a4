"""Any-angle smoothing of a grid path by line-of-sight shortcuts.

Visibility: the straight segment between two cell centres must not touch any obstacle cell, obstacle cells
being **closed** unit squares / cubes centred on integer coordinates.  A segment through the shared corner of
two diagonal obstacles therefore is blocked, consistently with the ICD's no-corner-cutting move rule (every
valid grid move is itself visible).

The check is exact, in integer arithmetic: along p + t (q - p), t in [0, 1], axis k crosses a cell boundary
(a half-integer) at t = (2m + 1) / (2 |d_k|), m = 0 .. |d_k| - 1.  With L = lcm of the 2|d_k| every crossing
is an integer s / L.  Between crossings the segment lies in one cell; at a crossing it touches, for each axis
crossing there, both cells on either side of the boundary.  The touched cells are therefore the start cell
plus, for every crossing, the product over axes of {cell} or {cell, cell +- 1}.  The traversal is bounded by
sum |d_k| crossings.

Smoothing is greedy: from the current waypoint, the shortcut is extended along the path while the next path
cell is still visible; the last visible cell becomes the next waypoint.  Each shortcut is a straight segment
between two points of the grid path, so the result is never longer than the grid path (triangle inequality).

This module imports only numpy and the standard library.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from services.planner.grid import Cell


def touched_cells(p: Cell, q: Cell) -> list[Cell]:
    """Every cell whose closed unit box the segment p -> q (cell centres) touches, each once."""
    d = [b - a for a, b in zip(p, q, strict=False)]
    nz = [abs(v) for v in d if v]
    if not nz:
        return [tuple(p)]
    lcm = 1
    for v in nz:
        lcm = lcm * (2 * v) // math.gcd(lcm, 2 * v)
    crossings: dict[int, list[int]] = {}
    for k, v in enumerate(d):
        if v:
            step = lcm // (2 * abs(v))
            for m in range(abs(v)):
                crossings.setdefault((2 * m + 1) * step, []).append(k)
    seen = {tuple(p)}
    out = [tuple(p)]
    for s in sorted(crossings):
        axes = crossings[s]
        choices: list[tuple[int, ...]] = []
        for k, v in enumerate(d):
            num = p[k] * lcm + s * v  # coordinate * L at t = s / L
            if k in axes:  # exactly on a boundary: num / L is a half-integer
                lo = (2 * num - lcm) // (2 * lcm)
                choices.append((lo, lo + 1))
            else:
                choices.append(((2 * num + lcm) // (2 * lcm),))
        for cell in itertools.product(*choices):
            if cell not in seen:
                seen.add(cell)
                out.append(cell)
    return out


def visible(occ: np.ndarray, p: Cell, q: Cell) -> bool:
    """True iff the segment between the centres of p and q touches no obstacle cell and stays in the map."""
    shape = occ.shape
    for c in touched_cells(p, q):
        if not all(0 <= v < s for v, s in zip(c, shape, strict=False)) or occ[c]:
            return False
    return True


def smooth_path(occ: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Greedy line-of-sight shortcuts of a valid grid path; returns float64 waypoints (cell centres)."""
    cells = [tuple(int(v) for v in c) for c in path]
    if len(cells) <= 2:
        return np.asarray(cells, dtype=np.float64).reshape(len(cells), occ.ndim)
    out = [cells[0]]
    i = 0
    n = len(cells)
    for _ in range(n):
        if i >= n - 1:
            break
        j = i + 1
        while j + 1 < n and visible(occ, cells[i], cells[j + 1]):
            j += 1
        out.append(cells[j])
        i = j
    return np.asarray(out, dtype=np.float64)
