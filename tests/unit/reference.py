"""Plain-Python reference Dijkstra with the ICD's move rules, independent of the planner's code."""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np


def _moves(ndim: int) -> list[tuple[tuple[int, ...], float]]:
    return [
        (o, math.sqrt(sum(c * c for c in o))) for o in itertools.product((-1, 0, 1), repeat=ndim) if any(o)
    ]


def _allowed(occ: np.ndarray, a: tuple[int, ...], o: tuple[int, ...]) -> bool:
    """Every cell of the box spanned by a and a + o must be inside the map and free."""
    ranges = [(p,) if d == 0 else (p, p + d) for p, d in zip(a, o, strict=False)]
    for cell in itertools.product(*ranges):
        if not all(0 <= c < s for c, s in zip(cell, occ.shape, strict=False)) or occ[cell]:
            return False
    return True


def dijkstra(occ: np.ndarray, goal: tuple[int, ...]) -> dict[tuple[int, ...], float]:
    """Distance from every reachable cell to ``goal`` [cells]."""
    occ = np.asarray(occ) != 0
    dist = {goal: 0.0}
    heap = [(0.0, goal)]
    moves = _moves(occ.ndim)
    done: set[tuple[int, ...]] = set()
    while heap:
        d, c = heapq.heappop(heap)
        if c in done:
            continue
        done.add(c)
        for o, w in moves:
            if _allowed(occ, c, o):
                u = tuple(p + q for p, q in zip(c, o, strict=False))
                nd = d + w
                if nd < dist.get(u, math.inf):
                    dist[u] = nd
                    heapq.heappush(heap, (nd, u))
    return dist


def distance_array(occ: np.ndarray, goal: tuple[int, ...]) -> np.ndarray:
    out = np.full(np.shape(occ), math.inf)
    for c, d in dijkstra(occ, goal).items():
        out[c] = d
    return out


def is_valid_path(occ: np.ndarray, path: np.ndarray) -> bool:
    """Consecutive cells are allowed moves."""
    occ = np.asarray(occ) != 0
    cells = [tuple(int(v) for v in p) for p in path]
    if not cells or occ[cells[0]]:
        return False
    for a, b in zip(cells, cells[1:], strict=False):
        o = tuple(q - p for p, q in zip(a, b, strict=False))
        if not any(o) or max(abs(c) for c in o) > 1 or not _allowed(occ, a, o):
            return False
    return True
