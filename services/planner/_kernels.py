"""Kernels of the neural field's exact equilibrium solver, written once for two forms: plain Python (this
module: it imports no numba) and numba's compiled dispatchers built from it (``_jit.compile_module``); which
form runs is ``services.planner.kernels``' choice (docs/planner.md, "Cold start and memory").  Both forms
run the same code: only numba-compilable Python here, and plain-``math`` scalars.

All arrays are flat views of a grid padded by one obstacle cell on every side, so a neighbour of an interior
cell is always a valid index.  Per cell: ``occ`` (uint8, 1 = obstacle), ``dist`` (float64, D = distance to the
goal [cells], inf = unknown), ``closed`` (uint8, 1 = settled: D is exact), ``parent`` (int8, the move index m
such that ``cell + off[m]`` is the neighbour that gave D; -1 none).  Between kernel calls the open set is
a list ``hnode[:hsize]`` (``hpos[cell]`` its index, -1 outside).  ``search`` keeps it in a radix heap
(docs/planner.md, "The search's queue"); ``decrease`` and ``search_directed`` in an indexed 4-ary heap
(``hkey``, ``hg``, ``hnode``, ``hpos``, ``hsize``) with decrease-key, one entry per cell, ``hg[i]`` the D of
the entry's cell kept next to its key; order: smaller key first, on equal keys the larger D first.

``need[m]`` is the corner-rule table ``grid.BOX_BITS``: move m from c is valid iff every neighbour k of c with
bit k set in ``need[m]`` is free.  The opposite of move m is ``nm - 1 - m`` (lexicographic offset table).
``offc[m]`` is offset m as (dx, dy, dz) (dz = 0 in 2D), used to evaluate the heuristic without divisions.

The directed kernels (``search_directed``, ``climb_directed``; cost "time" / "energy",
services/planner/costs.py) evaluate a move's cost where they relax it, from the current ``cur`` (one row
(x, y, z) per padded cell, or a single row for a uniform current), the move tables ``unit`` / ``step`` [m]
and the planning speed, with the crab law compiled from ``services.geometry.crab_ground_speed`` itself (one
formula for planner and kernels).

Compiled, every helper (``@inline``) is inlined into its kernel (``inline="always"``): a call between compiled
functions passes each array as a struct and adjusts its reference count, which cost more than the heap
operation itself.  Uncompiled, the arrays are passed as memoryviews (their elements are Python numbers).
"""

from __future__ import annotations

import math

import numpy as np

from services import geometry
from services.planner._jit import inline, kernel, twin

SQRT2 = math.sqrt(2.0)
SQRT3 = math.sqrt(3.0)
INF = math.inf


@inline
def _free_bits(occ, off, c):
    bits = 0
    for k in range(off.shape[0]):
        if occ[c + off[k]] == 0:
            bits |= 1 << k
    return bits


@inline
def _coords(c, shp):
    """(x, y, z) of flat padded cell c (z = 0 in 2D)."""
    if shp.shape[0] == 2:
        s1 = shp[1]
        return c // s1, c % s1, 0
    s2 = shp[2]
    q = c // s2
    return q // shp[1], q % shp[1], c % s2


@inline
def _octile(a, b, d):
    """3D-octile length of the coordinate differences |a|, |b|, |d| [cells] (2D octile for d = 0)."""
    a = abs(a)
    b = abs(b)
    d = abs(d)
    if a < b:
        a, b = b, a
    if b < d:
        b, d = d, b
    if a < b:
        a, b = b, a
    return (a - b) + SQRT2 * (b - d) + SQRT3 * d


@inline
def _heur(c, t, shp):
    """Octile / 3D-octile distance between flat cells c and t [cells] (consistent for these moves)."""
    cx, cy, cz = _coords(c, shp)
    tx, ty, tz = _coords(t, shp)
    return _octile(cx - tx, cy - ty, cz - tz)


_crab = inline(geometry.crab_ground_speed)


@inline
def _move_cost(a, m, off, cur, unit, step, speed, mode):
    """Directed cost of move m from flat cell a (costs.move_cost); the current is the mean of its ends'."""
    if cur.shape[0] == 1:
        i = 0
        j = 0
    else:
        i = a
        j = a + off[m]
    cx = 0.5 * (cur[i, 0] + cur[j, 0])
    cy = 0.5 * (cur[i, 1] + cur[j, 1])
    cz = 0.5 * (cur[i, 2] + cur[j, 2])
    ux = unit[m, 0]
    uy = unit[m, 1]
    uz = unit[m, 2]
    along = cx * ux + cy * uy + cz * uz
    g = _crab(along, cx * cx + cy * cy + cz * cz, speed)
    if not g > 0.0:
        return INF
    if mode == 0:
        return step[m] / g
    s = min(max(speed, 2.0 * along - g), g)
    wx = s * ux - cx
    wy = s * uy - cy
    wz = s * uz - cz
    w2 = wx * wx + wy * wy + wz * wz
    return w2 * math.sqrt(w2) * step[m] / s


# -- the open set: an indexed 4-ary min-heap, moved by holes (one store per level) --------------------------


@inline
def _before(ka, ga, kb, gb):
    """Heap order: smaller key first; on equal keys the larger D (nearer the target) first."""
    return (ka < kb) | ((ka == kb) & (ga > gb))


@inline
def _place(i, key, g, node, hkey, hg, hnode, hpos):
    hkey[i] = key
    hg[i] = g
    hnode[i] = node
    hpos[node] = i


@inline
def _sift_up(i, key, g, node, hkey, hg, hnode, hpos):
    """Move the hole at i towards the root until (key, g, node) fits there, then store it."""
    while i > 0:
        p = (i - 1) >> 2
        kp = hkey[p]
        gp = hg[p]
        if not _before(key, g, kp, gp):
            break
        _place(i, kp, gp, hnode[p], hkey, hg, hnode, hpos)
        i = p
    _place(i, key, g, node, hkey, hg, hnode, hpos)


@inline
def _sift_down(i, size, key, g, node, hkey, hg, hnode, hpos):
    """Move the hole at i towards the leaves until (key, g, node) fits there, then store it."""
    while True:
        first = 4 * i + 1
        if first >= size:
            break
        best = first
        bk = hkey[first]
        bg = hg[first]
        if first + 4 <= size:  # all four children: select without data-dependent branches
            for ch in range(first + 1, first + 4):
                kc = hkey[ch]
                gc = hg[ch]
                b = _before(kc, gc, bk, bg)
                best = ch if b else best
                bk = kc if b else bk
                bg = gc if b else bg
        else:
            for ch in range(first + 1, size):
                kc = hkey[ch]
                gc = hg[ch]
                if _before(kc, gc, bk, bg):
                    best = ch
                    bk = kc
                    bg = gc
        if not _before(bk, bg, key, g):
            break
        _place(i, bk, bg, hnode[best], hkey, hg, hnode, hpos)
        i = best
    _place(i, key, g, node, hkey, hg, hnode, hpos)


@inline
def _insert(u, key, g, hkey, hg, hnode, hpos, size):
    """Insert u with (key, g), or lower its key (keys only ever decrease here); returns the new size."""
    i = hpos[u]
    if i < 0:
        i = size
        size += 1
    _sift_up(i, key, g, u, hkey, hg, hnode, hpos)
    return size


@inline
def _remove_min(hkey, hg, hnode, hpos, size):
    """Remove and return the first cell of a heap of ``size`` entries (the caller's size becomes size - 1)."""
    c = hnode[0]
    last = size - 1
    hpos[c] = -1
    if last > 0:
        _sift_down(0, last, hkey[last], hg[last], hnode[last], hkey, hg, hnode, hpos)
    return c


@inline
def _push_or_decrease(u, key, g, hkey, hg, hnode, hpos, hsize):
    hsize[0] = _insert(u, key, g, hkey, hg, hnode, hpos, hsize[0])


@inline
def _pop(hkey, hg, hnode, hpos, hsize):
    c = _remove_min(hkey, hg, hnode, hpos, hsize[0])
    hsize[0] -= 1
    return c


@inline
def _heapify(hkey, hg, hnode, hpos, hsize):
    size = hsize[0]
    for i in range((size - 2) // 4, -1, -1):
        _sift_down(i, size, hkey[i], hg[i], hnode[i], hkey, hg, hnode, hpos)


# -- solver ----------------------------------------------------------------------------------------------


#: Index of the single set bit of a 32-bit power of two ``b``: ``_DEBRUIJN[(b * 0x077CB531 >> 27) & 31]``.
_DEBRUIJN = np.array(
    [0, 1, 28, 2, 29, 14, 24, 3, 30, 22, 20, 15, 25, 17, 4, 8]
    + [31, 27, 13, 23, 21, 19, 16, 7, 26, 12, 18, 6, 11, 5, 10, 9],
    dtype=np.int64,
)


def valid_table(need):
    """``table[bits]``: bit m set iff move m is valid (corner rule) given the free-neighbour mask ``bits``
    (2D: 256 entries; numpy, built once per field)."""
    bits = np.arange(1 << need.shape[0], dtype=np.int64)[:, None]
    ok = (bits & need[None, :]) == need[None, :]
    return (ok.astype(np.int64) << np.arange(need.shape[0], dtype=np.int64)).sum(axis=1)


# -- the search's open set: a monotone radix heap over the keys' bit patterns ---------------------------

#: The distance search's keys drop their 12 lowest bits (``bits & KEY_GRAIN``: rounded down to 4096 units in
#: the last place, at most 4e-9 cells below 8192).  A key D + h is a + b√2 (+ c√3) with integer move counts,
#: so keys that are equal in exact arithmetic differ only by rounding (a few units in the last place) and now
#: tie (bucket 0, last in first out) instead of being sorted by their rounding errors; keys that differ in
#: exact arithmetic differ by far more than the grain (docs/planner.md, "The search's queue").
KEY_GRAIN = ~((1 << 12) - 1)


@twin("lowbit")
def _lowbit(b):
    """Index of the single set bit of a power of two 0 < b < 2**32 (compiled: ``tzcnt``)."""
    return _DEBRUIJN[((b * 0x077CB531) >> 27) & 31]


@twin("bitlen")
def _bitlen(x):
    """Number of significant bits of an integer 0 <= x < 2**63 (0 for 0; compiled: ``64 - lzcnt``)."""
    b = 0
    if x >> 32:
        x >>= 32
        b += 32
    if x >> 16:
        x >>= 16
        b += 16
    if x >> 8:
        x >>= 8
        b += 8
    if x >> 4:
        x >>= 4
        b += 4
    if x >> 2:
        x >>= 2
        b += 2
    if x >> 1:
        x >>= 1
        b += 1
    return b + x


@inline
def _compact(head, nxt, hnode, hg, dist, closed):
    """Free every stale entry of the radix heap (its cell settled, or reached again at a lower D); returns
    (the free list, the number of entries freed)."""
    free = -1
    gone = 0
    for b in range(64):
        e = head[b]
        prev = -1
        while e >= 0:
            ne = nxt[e]
            u = hnode[e]
            if closed[u] == 0 and hg[e] == dist[u]:
                prev = e
            else:
                if prev < 0:
                    head[b] = ne
                else:
                    nxt[prev] = ne
                nxt[e] = free
                free = e
                gone += 1
            e = ne
    return free, gone


@inline
def _open_list(head, nxt, hnode, hg, hkey, hpos, dist, closed, live):
    """The radix heap's open set back as a plain list (``hnode[:k]``, ``hpos``, keys D): the one live entry
    of each open cell (D strictly decreases per entry); returns k."""
    cells = np.empty(live, dtype=np.int64)
    k = 0
    for b in range(64):
        e = head[b]
        while e >= 0:
            u = hnode[e]
            if closed[u] == 0 and hg[e] == dist[u]:
                cells[k] = u
                k += 1
            e = nxt[e]
    for i in range(k):
        u = cells[i]
        hnode[i] = u
        hpos[u] = i
        hg[i] = dist[u]
        hkey[i] = dist[u]
    return k


@kernel
def search(
    occ, off, cost, need, dist, closed, parent, hkey, hkeyi, hg, hnode, hpos, hsize, shp, offc, target,
    counter, vtab, nxt,
):
    """Settle cells in order of D + h(target) until ``target`` is settled (or, target < 0, to exhaustion).

    Each settled cell applies the network update x_j - d_ij (here: D_i + d_ij) to its neighbours -- the
    ordered relaxation of the field's equilibrium equation.  The open set is re-keyed for the current target
    first, so a field can be resumed for a new start.  Returns 1 if the target is settled, 0 if it is
    unreachable.  ``off`` has 8 (2D) or 26 (3D) moves; in 2D ``vtab`` is the valid-move mask of every
    free-neighbour mask (256 entries, :func:`valid_table`), 3D evaluates the 26 boxes per cell.

    The open set is a radix heap (docs/planner.md, "The search's queue"): with a consistent heuristic the
    keys popped never decrease, and the bit patterns of non-negative floats order as the floats, so an
    entry lives in bucket ``bitlen(bits(key) ^ bits(last popped key))`` (64 buckets, singly linked lists
    through ``nxt`` over the entries ``hkey`` / ``hkeyi`` (the same buffer as int64) / ``hg`` / ``hnode``);
    bucket 0 holds the keys equal to the last one and is a stack, so equal keys pop last in, first out.  A
    lower D for an open cell adds an entry (the old one is stale: ``hg != dist``, skipped when met).  A key
    that rounding puts below the last popped one (by an ulp) is lifted to it.  Between calls the open set is
    a plain list (``hnode[:hsize]``, ``hpos``), which the other kernels' 4-ary heap also reads.
    """
    nm = off.shape[0]
    goal_directed = target >= 0
    tx, ty, tz = _coords(target if goal_directed else 0, shp)
    cap = hkey.shape[0]
    head = np.full(64, -1, dtype=np.int64)
    size = hsize[0]
    last = 0
    for i in range(size):
        u = hnode[i]
        hpos[u] = -1
        hg[i] = dist[u]
        hkey[i] = dist[u] + (_heur(u, target, shp) if goal_directed else 0.0)
        hkeyi[i] = hkeyi[i] & KEY_GRAIN
        if i == 0 or hkeyi[i] < last:
            last = hkeyi[i]
    for i in range(size):
        b = _bitlen(hkeyi[i] ^ last)
        nxt[i] = head[b]
        head[b] = i
    free = -1  # free entries (a stack through nxt); entries >= top were never used in this call
    top = size
    live = size
    settled = 0
    done = goal_directed and closed[target] == 1
    while live > 0 and not done:
        e = head[0]
        if e < 0:  # bucket 0 empty: the smallest key of the lowest non-empty bucket becomes ``last``
            b = 1
            while head[b] < 0:
                b += 1
            mn = -1
            e = head[b]
            while e >= 0:
                u = hnode[e]
                if closed[u] == 0 and hg[e] == dist[u] and (mn < 0 or hkeyi[e] < mn):
                    mn = hkeyi[e]
                e = nxt[e]
            if mn >= 0:
                last = mn
            e = head[b]
            head[b] = -1
            while e >= 0:  # every entry moves to a lower bucket; stale ones are freed
                ne = nxt[e]
                u = hnode[e]
                if closed[u] == 0 and hg[e] == dist[u]:
                    bb = _bitlen(hkeyi[e] ^ last)
                    nxt[e] = head[bb]
                    head[bb] = e
                else:
                    nxt[e] = free
                    free = e
                    live -= 1
                e = ne
            continue
        head[0] = nxt[e]
        nxt[e] = free
        free = e
        live -= 1
        c = hnode[e]
        if closed[c] == 1 or hg[e] != dist[c]:
            continue
        closed[c] = 1
        settled += 1
        dc = dist[c]
        cx, cy, cz = _coords(c, shp)
        cx -= tx
        cy -= ty
        cz -= tz
        done = c == target
        # free / settled neighbour masks with fixed trip counts (8 in 2D, 26 in 3D), so the loops unroll
        if nm == 8:
            fr = 0
            shut = 0
            for k in range(8):
                fr |= (occ[c + off[k]] == 0) << k
                shut |= (closed[c + off[k]] != 0) << k
            cand = vtab[fr] & ~shut
        else:
            fr = 0
            shut = 0
            for k in range(26):
                fr |= (occ[c + off[k]] == 0) << k
                shut |= (closed[c + off[k]] != 0) << k
            cand = 0
            for m in range(26):
                nb = need[m]
                cand |= ((fr & nb) == nb) << m
            cand &= ~shut
        while cand != 0:
            low = cand & -cand
            cand ^= low
            m = _lowbit(low)
            u = c + off[m]
            nd = dc + cost[m]
            if nd < dist[u]:
                dist[u] = nd
                parent[u] = nm - 1 - m
                key = nd
                if goal_directed:
                    key += _octile(cx + offc[m, 0], cy + offc[m, 1], cz + offc[m, 2])
                if free < 0 and top == cap:  # every entry in use: drop the stale ones (there is room then)
                    free, gone = _compact(head, nxt, hnode, hg, dist, closed)
                    live -= gone
                if free >= 0:
                    e = free
                    free = nxt[e]
                else:
                    e = top
                    top += 1
                hkey[e] = key
                hg[e] = nd
                hnode[e] = u
                kb = hkeyi[e] & KEY_GRAIN
                if kb < last:
                    kb = last
                hkeyi[e] = kb
                bb = _bitlen(kb ^ last)
                nxt[e] = head[bb]
                head[bb] = e
                live += 1
    k = _open_list(head, nxt, hnode, hg, hkey, hpos, dist, closed, live)
    hsize[0] = k
    counter[0] += settled
    if goal_directed:
        return 1 if closed[target] == 1 else 0
    return 1


@kernel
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


# -- blocking: which settled cells lose their D (``invalidate``) ----------------------------------------
# ``closed`` of a cell of the affected set while ``invalidate`` runs (1 = settled, 0 = not, as elsewhere):
_PENDING = 2  # affected, no settled neighbour
_EDGE = 5  # affected, a settled neighbour, none that may give its D
_TIE = 3  # affected, a settled neighbour may give its D: on the heap
_FAILED = 4  # affected, looked at: no settled neighbour gives its D


@inline
def _band(d, tol_rel, dcap):
    """How far a sum D_j + d_m may be from D = d and still give it: ``tol_rel * max(1, d)`` below ``dcap``,
    0 (equal) above (``invalidate``'s docstring says why that is exact)."""
    return tol_rel * max(1.0, d) if d < dcap else 0.0


@inline
def _tie_move(occ, off, cost, need, dist, closed, c, tol_rel, dcap):
    """A valid move m from free cell c to a settled neighbour j that gives D_c (within ``_band``; the first in
    offset order); -1 if none (or c is an obstacle)."""
    if occ[c] != 0:
        return -1
    dc = dist[c]
    band = _band(dc, tol_rel, dcap)
    bits = _free_bits(occ, off, c)
    for m in range(off.shape[0]):
        nb = need[m]
        if bits & nb == nb:
            j = c + off[m]
            if closed[j] == 1 and abs(dist[j] + cost[m] - dc) <= band:
                return m
    return -1


@inline
def _tie_push(u, key, hk, hn, size):
    """Push u with key D onto ``invalidate``'s binary min-heap ``hk`` / ``hn`` of ``size`` entries; returns
    the new size."""
    i = size
    while i > 0:
        p = (i - 1) >> 1
        if hk[p] <= key:
            break
        hk[i] = hk[p]
        hn[i] = hn[p]
        i = p
    hk[i] = key
    hn[i] = u
    return size + 1


@inline
def _tie_pop(hk, hn, size):
    """Remove the first entry of that heap (read ``hn[0]`` first); returns the new size."""
    size -= 1
    key = hk[size]
    u = hn[size]
    i = 0
    while True:
        ch = 2 * i + 1
        if ch >= size:
            break
        if ch + 1 < size and hk[ch + 1] < hk[ch]:
            ch += 1
        if hk[ch] >= key:
            break
        hk[i] = hk[ch]
        hn[i] = hn[ch]
        i = ch
    if size > 0:
        hk[i] = key
        hn[i] = u
    return size


@kernel
def invalidate(occ, off, cost, need, dist, closed, parent, roots, queue, tol_rel, dcap):
    """Unsettle the settled cells whose D is no longer known exact after cells became obstacles; returns
    the number of them next to a settled cell, listed in ``queue[:k]`` (every one unsettled has D = inf,
    parent -1; the others cannot take a tentative D, so ``rebuild_frontier`` needs only these).

    Affected (the set A): every settled root whose cell is now an obstacle or whose parent move is no longer
    valid, and all its descendants through ``parent``.  A free cell of A is **kept** (settled, its D and
    subtree unchanged) if it has a valid move of cost d to a settled cell j whose D_j + d gives its D
    (``_band``: equal-cost paths are common on octile grids), and so is every descendant of a kept cell
    (its parent move is valid: it is not a root); any other is unsettled.  Exact: blocking only removes
    moves, so no D can fall, and a cell with a valid move of cost d to a cell whose D_j is exact has
    D <= D_j + d = its old D <= D, so it keeps it.  The cells that may have such a j (``_TIE``: a settled
    neighbour outside A, or a kept one since, gives their D) are looked at in increasing D (a binary heap
    over D), and a cell kept keeps its subtree at once (depth first through ``parent``), so
    when a cell is looked at every cell of smaller D has its final status (a cell is kept only by a look or
    by a kept ancestor, both of smaller D; a tie neighbour has D_j <= D - 1 + band): a neighbour settled
    then is outside A (exact: its parent chain is intact) or kept (exact by induction).  d >= 1 makes
    D_j < D, so no cell is kept on its own account, and every kept cell's parent is settled, as the resumed
    search needs.

    The sums are floats, and equal path lengths summed in another order differ in the last bits, so below
    D = ``dcap`` a tie is D_j + d within ``tol_rel * max(1, D)`` (the climb's 1e-12), above it an exact
    equality.  That is exact too: a stored D is a float sum along a path of <= D moves, off by at most
    u D^2 (u = 2^-53), so the real lengths differ by at most tol_rel D + 3 u D^2; their difference is
    a + b sqrt2 (+ c sqrt3) with integers a, b, c and conjugates at most 2 D, and its norm, a nonzero integer
    unless it is 0, bounds it below by 1 / (2D) in 2D and 1 / (2D)^3 in 3D; with ``dcap`` 5e4 (2D) or 500
    (3D) the bound is the larger, so the real lengths are equal, the kept D is the one a fresh solve would
    sum to rounding, and the tests' 1e-9 holds.  docs/planner.md, "Incremental updates"."""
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
            closed[r] = _PENDING
            parent[r] = -1  # a root: its move is gone (its children still point at it)
            queue[qn] = r
            qn += 1
    head = 0
    while head < qn:  # A, breadth first
        c = queue[head]
        head += 1
        for m in range(nm):
            u = c - off[m]
            if 0 <= u < n and closed[u] == 1 and parent[u] == m:
                closed[u] = _PENDING
                queue[qn] = u
                qn += 1
    hk = np.empty(qn, dtype=np.float64)
    hn = np.empty(qn, dtype=np.int64)
    hs = 0
    for i in range(qn):  # its cells next to a settled one (outside A now): _EDGE, or _TIE if it may give D
        c = queue[i]
        dc = 0.0
        band = -1.0  # D and its band read only next to a settled cell (most of A is not)
        s = _PENDING
        for m in range(nm):
            u = c + off[m]
            if closed[u] == 1:
                if band < 0.0:
                    dc = dist[c]
                    band = _band(dc, tol_rel, dcap)
                s = _EDGE
                if abs(dist[u] + cost[m] - dc) <= band:
                    s = _TIE
                    break
        closed[c] = s
        if s == _TIE:
            hs = _tie_push(c, dc, hk, hn, hs)
    stack = np.empty(qn, dtype=np.int64)
    while hs > 0:  # the candidates in increasing D
        c = hn[0]
        hs = _tie_pop(hk, hn, hs)
        if closed[c] != _TIE:
            continue
        m = _tie_move(occ, off, cost, need, dist, closed, c, tol_rel, dcap)
        if m < 0:
            closed[c] = _FAILED
            continue
        parent[c] = m
        closed[c] = 1
        stack[0] = c
        top = 1
        while top > 0:  # c and its subtree keep their D; a neighbour they may give its D becomes a candidate
            top -= 1
            k = stack[top]
            dk = dist[k]
            for mm in range(nm):
                u = k + off[mm]
                s = closed[u]
                if s == _PENDING or s == _EDGE or s == _TIE:
                    if parent[u] == nm - 1 - mm:  # a child (the move back to k)
                        closed[u] = 1
                        stack[top] = u
                        top += 1
                    elif s != _TIE:
                        closed[u] = _EDGE
                        if abs(dk + cost[mm] - dist[u]) <= _band(dist[u], tol_rel, dcap):
                            closed[u] = _TIE
                            hs = _tie_push(u, dist[u], hk, hn, hs)
    k = 0
    for i in range(qn):  # unsettle the others; list those next to a settled cell (the new frontier's)
        c = queue[i]
        s = closed[c]
        if s != 1:
            closed[c] = 0
            dist[c] = INF
            parent[c] = -1
            if s != _PENDING:  # _EDGE or _FAILED (a failed look had a settled neighbour)
                queue[k] = c
                k += 1
    return k


@kernel
def rebuild_frontier(occ, off, cost, need, dist, closed, parent, hkey, hg, hnode, hpos, hsize, queue, qn):
    """Recompute the open set after :func:`invalidate`: tentative D of each unsettled cell next to a settled
    one = min over its settled valid neighbours of D_j + d_ij (the field equation restricted to settled
    inputs).  Blocking only shrinks the settled set and the valid moves, so those cells are the old open
    cells (``hnode[:hsize]``) and the cells ``invalidate`` unsettled (``queue[:qn]``, already D = inf,
    parent -1): the work is local to the change and the frontier, not a pass over the grid.  The open set
    becomes the list of the ones with a finite D.  (The resets are stores through an index list, as in
    ``invalidate``; a compiled masked int8 store pass over the whole grid was once miscompiled on one
    CPU/LLVM combination, which is why the grid-wide version reset in numpy.)"""
    nm = off.shape[0]
    size = hsize[0]
    cand = np.empty(size + qn, dtype=np.int64)
    k = 0
    for i in range(size):
        u = hnode[i]
        hpos[u] = -1
        if closed[u] == 0:
            dist[u] = INF
            parent[u] = -1
            cand[k] = u
            k += 1
    for i in range(qn):
        cand[k] = queue[i]
        k += 1
    out = 0
    for i in range(k):
        u = cand[i]
        if occ[u] != 0:
            continue
        bits = _free_bits(occ, off, u)
        best = INF
        bm = -1
        for m in range(nm):
            nb = need[m]
            if bits & nb == nb:
                j = u + off[m]
                v = dist[j] + cost[m]
                if closed[j] == 1 and v < best:
                    best = v
                    bm = m
        if bm >= 0:
            dist[u] = best
            parent[u] = bm
            hnode[out] = u
            hpos[u] = out
            hkey[out] = best
            hg[out] = best
            out += 1
    hsize[0] = out


@kernel
def decrease(occ, off, cost, need, dist, closed, parent, hkey, hg, hnode, hpos, hsize, seeds, counter):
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
            _push_or_decrease(s, best, best, hkey, hg, hnode, hpos, hsize)
    n = dist.shape[0]
    for _ in range(n * nm + 1):
        if hsize[0] == 0:
            break
        c = _pop(hkey, hg, hnode, hpos, hsize)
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
                _push_or_decrease(u, nd, nd, hkey, hg, hnode, hpos, hsize)


# -- directed costs (time / energy) ----------------------------------------------------------------------


@kernel
def along_max(cur, unit, out):
    """``out[m]`` = the largest ``cur[i] . unit[m]`` over the rows i of ``cur`` (costs.along_bounds, one pass
    for every direction)."""
    nm = unit.shape[0]
    for m in range(nm):
        out[m] = -INF
    for i in range(cur.shape[0]):
        cx = cur[i, 0]
        cy = cur[i, 1]
        cz = cur[i, 2]
        for m in range(nm):
            a = cx * unit[m, 0] + cy * unit[m, 1] + cz * unit[m, 2]
            if a > out[m]:
                out[m] = a


@inline
def _planes_h(dx, dy, dz, planes):
    """max(0, max_k planes[k] . (dx, dy, dz)): the heuristic of ``costs.heuristic_planes``."""
    h = 0.0
    for k in range(planes.shape[0]):
        v = planes[k, 0] * dx + planes[k, 1] * dy + planes[k, 2] * dz
        if v > h:
            h = v
    return h


@kernel
def search_directed(
    occ, off, need, dist, closed, parent, hkey, hkeyi, hg, hnode, hpos, hsize, shp, offc, target, counter,
    cur, unit, step, speed, mode, planes, wlow, nxt,
):
    """``search`` for directed costs: D(i) = min_j cost(i -> j) + D(j), solved from the goal over reversed
    edges (settling c relaxes each neighbour u with D_c + cost(u -> c)); keys D + h(u - target) with h the
    largest of the linear lower bounds ``planes`` (K x 3, per cell of displacement; K = 0: no heuristic,
    ``costs.heuristic_planes``; consistent, so the keys popped never decrease).  A move whose cost is inf
    (no positive over-ground speed) is never relaxed.  A uniform current's move costs are evaluated once per
    call (the same ``_move_cost``); in a current field a move is evaluated only if its lower bound ``wlow``
    (per direction, ``costs.move_costs`` shrunk by 1e-9) could improve its cell, so a cell reached at
    its final D skips the crab law for every later neighbour.  The open set is ``search``'s radix heap
    (the same buffers and rules: LIFO on equal keys, stale entries skipped, compaction when the pool is
    full, a plain list between calls)."""
    nm = off.shape[0]
    goal_directed = target >= 0 and planes.shape[0] > 0
    tx, ty, tz = _coords(target if target >= 0 else 0, shp)
    uniform = cur.shape[0] == 1
    wtab = np.empty(nm, dtype=np.float64)
    if uniform:
        for m in range(nm):
            wtab[m] = _move_cost(0, m, off, cur, unit, step, speed, mode)
    cap = hkey.shape[0]
    head = np.full(64, -1, dtype=np.int64)
    size = hsize[0]
    last = 0
    for i in range(size):
        u = hnode[i]
        hpos[u] = -1
        hg[i] = dist[u]
        h = 0.0
        if goal_directed:
            ux, uy, uz = _coords(u, shp)
            h = _planes_h(ux - tx, uy - ty, uz - tz, planes)
        hkey[i] = dist[u] + h
        if i == 0 or hkeyi[i] < last:
            last = hkeyi[i]
    for i in range(size):
        b = _bitlen(hkeyi[i] ^ last)
        nxt[i] = head[b]
        head[b] = i
    free = -1
    top = size
    live = size
    settled = 0
    done = target >= 0 and closed[target] == 1
    while live > 0 and not done:
        e = head[0]
        if e < 0:  # bucket 0 empty: the smallest key of the lowest non-empty bucket becomes ``last``
            b = 1
            while head[b] < 0:
                b += 1
            mn = -1
            e = head[b]
            while e >= 0:
                u = hnode[e]
                if closed[u] == 0 and hg[e] == dist[u] and (mn < 0 or hkeyi[e] < mn):
                    mn = hkeyi[e]
                e = nxt[e]
            if mn >= 0:
                last = mn
            e = head[b]
            head[b] = -1
            while e >= 0:
                ne = nxt[e]
                u = hnode[e]
                if closed[u] == 0 and hg[e] == dist[u]:
                    bb = _bitlen(hkeyi[e] ^ last)
                    nxt[e] = head[bb]
                    head[bb] = e
                else:
                    nxt[e] = free
                    free = e
                    live -= 1
                e = ne
            continue
        head[0] = nxt[e]
        nxt[e] = free
        free = e
        live -= 1
        c = hnode[e]
        if closed[c] == 1 or hg[e] != dist[c]:
            continue
        closed[c] = 1
        settled += 1
        dc = dist[c]
        cx, cy, cz = _coords(c, shp)
        cx -= tx
        cy -= ty
        cz -= tz
        done = c == target
        bits = _free_bits(occ, off, c)
        for m in range(nm):
            nb = need[m]
            if bits & nb != nb:
                continue
            u = c + off[m]
            if closed[u] == 1:
                continue
            back = nm - 1 - m  # the move u -> c (the corner box of a move is that of its reverse)
            if uniform:
                nd = dc + wtab[back]
            else:
                if dc + wlow[back] >= dist[u]:  # no cost of this direction can improve u
                    continue
                nd = dc + _move_cost(u, back, off, cur, unit, step, speed, mode)
            if nd < dist[u]:
                dist[u] = nd
                parent[u] = back
                key = nd
                if goal_directed:
                    key += _planes_h(cx + offc[m, 0], cy + offc[m, 1], cz + offc[m, 2], planes)
                if free < 0 and top == cap:  # every entry in use: drop the stale ones (there is room then)
                    free, gone = _compact(head, nxt, hnode, hg, dist, closed)
                    live -= gone
                if free >= 0:
                    e = free
                    free = nxt[e]
                else:
                    e = top
                    top += 1
                hkey[e] = key
                hg[e] = nd
                hnode[e] = u
                kb = hkeyi[e]
                if kb < last:
                    kb = last
                    hkeyi[e] = kb
                bb = _bitlen(kb ^ last)
                nxt[e] = head[bb]
                head[bb] = e
                live += 1
    k = _open_list(head, nxt, hnode, hg, hkey, hpos, dist, closed, live)
    hsize[0] = k
    counter[0] += settled
    if target >= 0:
        return 1 if closed[target] == 1 else 0
    return 1


@kernel
def climb_directed(occ, off, need, dist, start, eps_rel, out, cur, unit, step, speed, mode):
    """``climb`` for directed costs: step to the valid neighbour j minimising cost(i -> j) + D_j, the first in
    offset order within ``eps_rel * max(1, D_i)`` of the minimum with D_j < D_i."""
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
                v = dist[c + off[m]] + _move_cost(c, m, off, cur, unit, step, speed, mode)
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
                if dist[u] < dc and dist[u] + _move_cost(c, m, off, cur, unit, step, speed, mode) <= tol:
                    nxt = u
                    break
        if nxt < 0:
            return -k
        c = nxt
        out[k] = c
        k += 1
    return k if dist[c] == 0.0 else -k
