"""The distance field's search without compiled code: a bucketed Dijkstra in numpy, for the minutes when
numba's kernels are being compiled (a fresh install's first goals; docs/planner.md, "Cold start and memory").

Dial's buckets of width just under one cell: every move costs at least 1 cell, so a move from a cell of
bucket b lands in a later bucket, and every cell of the lowest bucket is final when it is taken.  A whole
bucket is therefore settled at once, each of its relaxations as one numpy operation over the bucket's cells
and their valid moves (the ICD's corner rule, ``grid.BOX_BITS``).  Dijkstra, not A*: the heuristic's
zero-cost moves would break the bucket argument, so a corner-to-corner search settles about 2.6 times the
cells of the compiled A*, at about 0.7 µs each instead of 0.15 µs, and with no compilation.

:func:`search` takes and leaves the state of the compiled ``search`` kernel (``services/planner/_kernels.py``:
padded flat arrays, the open set as a plain list ``hnode[:hsize]``), so a field continues in either form;
D is exact to rounding (the same sums of move costs; ties may pick another parent).
"""

from __future__ import annotations

import numpy as np

#: bucket width [cells]: under the smallest move cost (1) by more than the rounding of any D
WIDTH = 1.0 - 1e-6


def valid_moves(occ: np.ndarray, off: np.ndarray, need: np.ndarray) -> np.ndarray:
    """Per padded cell, bit m set iff move m is valid from it: the cell and every neighbour named by
    ``need[m]`` free (uint8 for 8 moves, uint32 for 26)."""
    n = occ.shape[0]
    nm = off.shape[0]
    dt = np.uint8 if nm <= 8 else np.uint32
    free = occ == 0
    around = np.zeros(n, dtype=dt)  # bit k: neighbour k free
    for k in range(nm):
        o = int(off[k])
        fk = np.zeros(n, dtype=bool)
        if o >= 0:
            fk[: n - o] = free[o:]
        else:
            fk[-o:] = free[: n + o]
        around |= fk.astype(dt) << dt(k)
    bits = np.zeros(n, dtype=dt)
    for m in range(nm):
        nb = dt(need[m])
        bits |= ((around & nb) == nb).astype(dt) << dt(m)
    bits[~free] = 0
    return bits


def search(occ: np.ndarray, off: np.ndarray, cost: np.ndarray, need: np.ndarray, dist: np.ndarray,
           closed: np.ndarray, parent: np.ndarray, hkey: np.ndarray, hg: np.ndarray, hnode: np.ndarray,
           hpos: np.ndarray, hsize: np.ndarray, counter: np.ndarray, target: int,
           moves: np.ndarray | None = None) -> int:
    """Settle cells in order of D, from the open set ``hnode[:hsize[0]]``, until ``target`` is settled (or,
    target < 0, every reachable cell); the open set is left as a plain list again.  1 if the target is
    settled (always for target < 0), 0 if it is unreachable.  ``moves``: :func:`valid_moves` of ``occ``
    (computed here if not given)."""
    nm = off.shape[0]
    bits = valid_moves(occ, off, need) if moves is None else moves
    nbytes = bits.dtype.itemsize
    opposite = (nm - 1 - np.arange(nm)).astype(parent.dtype)
    inv = 1.0 / WIDTH
    buckets: dict[int, list[np.ndarray]] = {}

    def add(cells: np.ndarray, d: np.ndarray) -> None:
        if len(cells) == 0:
            return
        b = (d * inv).astype(np.int64)
        lo, hi = int(b.min()), int(b.max())
        if lo == hi:
            buckets.setdefault(lo, []).append(cells)
            return
        for k in range(lo, hi + 1):
            part = cells[b == k]
            if len(part):
                buckets.setdefault(k, []).append(part)

    k = int(hsize[0])
    seeds = hnode[:k].astype(np.int64)
    hpos[seeds] = -1
    add(seeds, dist[seeds])
    mark = np.empty(occ.shape[0], dtype=np.int64)
    settled = 0
    done = target >= 0 and closed[target] == 1
    while buckets and not done:
        lowest = min(buckets)
        parts = buckets.pop(lowest)
        cs = parts[0] if len(parts) == 1 else np.concatenate(parts)
        cs = cs[closed[cs] == 0]
        cs = cs[(dist[cs] * inv).astype(np.int64) == lowest]  # entries whose D fell are in a lower bucket
        if len(cs) == 0:
            continue
        order = np.arange(len(cs))
        mark[cs] = order
        cs = cs[mark[cs] == order]  # each cell once
        closed[cs] = 1
        settled += len(cs)
        valid = np.unpackbits(bits[cs].view(np.uint8).reshape(len(cs), nbytes), axis=1,
                              bitorder="little")[:, :nm]
        row, m = np.nonzero(valid)
        src = cs[row]
        dst = src + off[m]
        open_ = closed[dst] == 0
        src, dst, m = src[open_], dst[open_], m[open_]
        nd = dist[src] + cost[m]
        better = nd < dist[dst]
        dst, nd, m = dst[better], nd[better], m[better]
        np.minimum.at(dist, dst, nd)
        won = dist[dst] == nd  # the lowest of several offers to one cell (ties: any of them)
        dst = dst[won]
        parent[dst] = opposite[m[won]]
        add(dst, nd[won])
        done = target >= 0 and closed[target] == 1
    rest = [p for parts in buckets.values() for p in parts]
    left = np.concatenate(rest) if rest else np.zeros(0, dtype=np.int64)
    left = np.unique(left[closed[left] == 0])
    n = len(left)
    hnode[:n] = left
    hpos[left] = np.arange(n)
    hg[:n] = dist[left]
    hkey[:n] = dist[left]
    hsize[0] = n
    counter[0] += settled
    if target >= 0:
        return 1 if closed[target] == 1 else 0
    return 1
