"""Compiled kernels of the neural field's exact equilibrium solver (the only module that imports numba).

All arrays are flat views of a grid padded by one obstacle cell on every side, so a neighbour of an interior
cell is always a valid index.  Per cell: ``occ`` (uint8, 1 = obstacle), ``dist`` (float64, D = distance to the
goal [cells], inf = unknown), ``closed`` (uint8, 1 = settled: D is exact), ``parent`` (int8, the move index m
such that ``cell + off[m]`` is the neighbour that gave D; -1 none).  The open set is an indexed binary heap
(``hkey``, ``hnode``, ``hpos``, ``hsize``) with decrease-key, so it never holds more than one entry per cell.

``need[m]`` is the corner-rule table ``grid.BOX_BITS``: move m from c is valid iff every neighbour k of c with
bit k set in ``need[m]`` is free.  The opposite of move m is ``nm - 1 - m`` (lexicographic offset table).
"""

from __future__ import annotations

import numpy as np
from numba import njit

SQRT2 = np.sqrt(2.0)
SQRT3 = np.sqrt(3.0)
INF = np.inf


@njit(cache=True)
def _free_bits(occ, off, c):
    bits = 0
    for k in range(off.shape[0]):
        if occ[c + off[k]] == 0:
            bits |= 1 << k
    return bits


@njit(cache=True)
def _heur(c, t, shp):
    """Octile / 3D-octile distance between flat cells c and t [cells] (consistent for these moves)."""
    if shp.shape[0] == 2:
        s1 = shp[1]
        a = abs(c // s1 - t // s1)
        b = abs(c % s1 - t % s1)
        if a < b:
            a, b = b, a
        return (a - b) + SQRT2 * b
    s2 = shp[2]
    s12 = shp[1] * s2
    a = abs(c // s12 - t // s12)
    b = abs((c // s2) % shp[1] - (t // s2) % shp[1])
    d = abs(c % s2 - t % s2)
    if a < b:
        a, b = b, a
    if b < d:
        b, d = d, b
    if a < b:
        a, b = b, a
    return (a - b) + SQRT2 * (b - d) + SQRT3 * d


@njit(cache=True)
def _less(i, j, hkey, hnode, dist):
    """Heap order: smaller key first; on equal keys the larger D (nearer the target) first."""
    ki = hkey[i]
    kj = hkey[j]
    if ki < kj:
        return True
    if ki > kj:
        return False
    return dist[hnode[i]] > dist[hnode[j]]


@njit(cache=True)
def _swap(i, j, hkey, hnode, hpos):
    ki = hkey[i]
    hkey[i] = hkey[j]
    hkey[j] = ki
    ni = hnode[i]
    hnode[i] = hnode[j]
    hnode[j] = ni
    hpos[hnode[i]] = i
    hpos[hnode[j]] = j


@njit(cache=True)
def _sift_up(i, hkey, hnode, hpos, dist):
    while i > 0:
        p = (i - 1) >> 1
        if _less(i, p, hkey, hnode, dist):
            _swap(i, p, hkey, hnode, hpos)
            i = p
        else:
            break


@njit(cache=True)
def _sift_down(i, size, hkey, hnode, hpos, dist):
    while True:
        lft = 2 * i + 1
        if lft >= size:
            break
        best = lft
        r = lft + 1
        if r < size and _less(r, lft, hkey, hnode, dist):
            best = r
        if _less(best, i, hkey, hnode, dist):
            _swap(best, i, hkey, hnode, hpos)
            i = best
        else:
            break


@njit(cache=True)
def _push_or_decrease(u, key, hkey, hnode, hpos, hsize, dist):
    i = hpos[u]
    if i < 0:
        i = hsize[0]
        hsize[0] = i + 1
        hkey[i] = key
        hnode[i] = u
        hpos[u] = i
    else:
        hkey[i] = key
    _sift_up(i, hkey, hnode, hpos, dist)


@njit(cache=True)
def _pop(hkey, hnode, hpos, hsize, dist):
    c = hnode[0]
    last = hsize[0] - 1
    hsize[0] = last
    hpos[c] = -1
    if last > 0:
        hkey[0] = hkey[last]
        hnode[0] = hnode[last]
        hpos[hnode[0]] = 0
        _sift_down(0, last, hkey, hnode, hpos, dist)
    return c


@njit(cache=True)
def search(occ, shp, off, cost, need, dist, closed, parent, hkey, hnode, hpos, hsize, target, counter):
    """Settle cells in order of D + h(target) until ``target`` is settled (or, target < 0, to exhaustion).

    Each settled cell applies the network update x_j - d_ij (here: D_i + d_ij) to its
    neighbours -- the ordered
    relaxation of the field's equilibrium equation.  The open set is re-keyed for the current target first, so
    a field can be resumed for a new start.  Returns 1 if the target is settled, 0 if it is unreachable.
    """
    nm = off.shape[0]
    size = hsize[0]
    for i in range(size):
        u = hnode[i]
        hkey[i] = dist[u] + (_heur(u, target, shp) if target >= 0 else 0.0)
    for i in range(size // 2 - 1, -1, -1):
        _sift_down(i, size, hkey, hnode, hpos, dist)
    n = dist.shape[0]
    for _ in range(n):
        if target >= 0 and closed[target] == 1:
            return 1
        if hsize[0] == 0:
            break
        c = _pop(hkey, hnode, hpos, hsize, dist)
        closed[c] = 1
        counter[0] += 1
        dc = dist[c]
        bits = _free_bits(occ, off, c)
        for m in range(nm):
            nb = need[m]
            if bits & nb != nb:
                continue
            u = c + off[m]
            if closed[u] == 1:
                continue
            nd = dc + cost[m]
            if nd < dist[u]:
                dist[u] = nd
                parent[u] = nm - 1 - m
                key = nd + (_heur(u, target, shp) if target >= 0 else 0.0)
                _push_or_decrease(u, key, hkey, hnode, hpos, hsize, dist)
    if target >= 0:
        return 1 if closed[target] == 1 else 0
    return 1


@njit(cache=True)
def climb(occ, off, cost, need, dist, start, eps_rel, out):
    """Gradient climb of the activity (descent of D) from ``start``: step to the valid neighbour j minimising
    D_j + d_ij, the first in offset order within ``eps_rel * max(1, D_i)`` of the minimum.

    Writes flat cells to ``out`` and returns their count; negative if the climb got stuck or hit the cap.
    """
    nm = off.shape[0]
    c = start
    out[0] = c
    k = 1
    for _ in range(out.shape[0] - 1):
        dc = dist[c]
        if dc == 0.0:
            return k
        bits = _free_bits(occ, off, c)
        best = INF
        for m in range(nm):
            nb = need[m]
            if bits & nb == nb:
                v = dist[c + off[m]] + cost[m]
                if v < best:
                    best = v
        if best == INF:
            return -k
        tol = best + eps_rel * max(1.0, dc)
        nxt = -1
        for m in range(nm):
            nb = need[m]
            if bits & nb == nb:
                u = c + off[m]
                if dist[u] + cost[m] <= tol and dist[u] < dc:
                    nxt = u
                    break
        if nxt < 0:
            return -k
        c = nxt
        out[k] = c
        k += 1
    return k if dist[c] == 0.0 else -k


@njit(cache=True)
def invalidate(occ, off, need, dist, closed, parent, roots, queue):
    """Unsettle every settled root whose cell is now an obstacle or whose parent move is no longer valid,
    and all its descendants in the parent tree (their D was derived through the broken move).  Returns the
    number of cells unsettled."""
    nm = off.shape[0]
    n = dist.shape[0]
    qn = 0
    for r in roots:
        if closed[r] != 1:
            continue
        bad = occ[r] != 0
        if not bad and parent[r] >= 0:
            nb = need[parent[r]]
            bad = _free_bits(occ, off, r) & nb != nb
        if bad:
            closed[r] = 0
            queue[qn] = r
            qn += 1
    head = 0
    while head < qn:
        c = queue[head]
        head += 1
        for m in range(nm):
            u = c - off[m]
            if 0 <= u < n and closed[u] == 1 and parent[u] == m:
                closed[u] = 0
                queue[qn] = u
                qn += 1
        dist[c] = INF
        parent[c] = -1
    return qn


@njit(cache=True)
def rebuild_frontier(occ, off, cost, need, dist, closed, parent, hkey, hnode, hpos, hsize):
    """Recompute the open set from the settled cells: tentative D of each unsettled cell = min over settled
    valid neighbours of D_j + d_ij (the field equation restricted to settled inputs).

    The caller first resets the unsettled cells (D = inf, parent = -1) and ``hpos`` (= -1) with numpy: a
    compiled masked int8 store loop was miscompiled on one tested CPU/LLVM combination.
    """
    nm = off.shape[0]
    n = dist.shape[0]
    hsize[0] = 0
    for c in range(n):
        if closed[c] == 0:
            continue
        bits = _free_bits(occ, off, c)
        dc = dist[c]
        for m in range(nm):
            nb = need[m]
            if bits & nb != nb:
                continue
            u = c + off[m]
            if closed[u] == 0 and dc + cost[m] < dist[u]:
                dist[u] = dc + cost[m]
                parent[u] = nm - 1 - m
    for c in range(n):
        if closed[c] == 0 and dist[c] < INF:
            _push_or_decrease(c, dist[c], hkey, hnode, hpos, hsize, dist)


@njit(cache=True)
def decrease(occ, off, cost, need, dist, closed, parent, hkey, hnode, hpos, hsize, seeds, counter):
    """Decrease propagation on a complete field after cells became free: seeds (cells next to a freed cell)
    take their best value over now-valid moves, then lower distances spread in Dijkstra order."""
    nm = off.shape[0]
    hsize[0] = 0
    for s in seeds:
        if occ[s] != 0:
            continue
        bits = _free_bits(occ, off, s)
        best = dist[s]
        bm = -1
        for m in range(nm):
            nb = need[m]
            if bits & nb == nb:
                v = dist[s + off[m]] + cost[m]
                if v < best:
                    best = v
                    bm = m
        if bm >= 0:
            dist[s] = best
            parent[s] = bm
            _push_or_decrease(s, best, hkey, hnode, hpos, hsize, dist)
    n = dist.shape[0]
    for _ in range(n * nm + 1):
        if hsize[0] == 0:
            break
        c = _pop(hkey, hnode, hpos, hsize, dist)
        closed[c] = 1
        counter[0] += 1
        dc = dist[c]
        bits = _free_bits(occ, off, c)
        for m in range(nm):
            nb = need[m]
            if bits & nb != nb:
                continue
            u = c + off[m]
            nd = dc + cost[m]
            if nd < dist[u]:
                dist[u] = nd
                parent[u] = nm - 1 - m
                _push_or_decrease(u, nd, hkey, hnode, hpos, hsize, dist)
