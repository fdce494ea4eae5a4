"""The search's radix heap (services/planner/_kernels.py, ``search``; docs/planner.md, "The search's
queue"): an entry pool too small for the pushes of a search is compacted (its stale entries freed) and the
search still settles exact distances, resumably; keys that tie pop last in, first out."""

from __future__ import annotations

import numpy as np
import pytest

from services.planner import _kernels
from services.planner.field import NeuralField

PLAIN = 10**12


def run_search(f: NeuralField, target: int, cap: int) -> None:
    """The plain ``search`` kernel on ``f``'s state, with an entry pool of ``cap`` entries."""
    hkey = np.empty(cap)
    hg = np.empty(cap)
    hnode = np.empty(cap, dtype=np.int32)
    nxt = np.empty(cap, dtype=np.int32)
    n = int(f._hsize[0])
    hnode[:n] = f._hnode[:n]
    args = (f._occ_flat, f._off, f._cost, f._need, f._dist, f._closed, f._parent, hkey, hkey.view(np.int64),
            hg,
            hnode, f._hpos, f._hsize, f._pshape, f._offc, target, f._counter, f._vtab, nxt)
    _kernels.search(*(memoryview(a) if isinstance(a, np.ndarray) else a for a in args))
    k = int(f._hsize[0])
    f._hnode[:k] = hnode[:k]


def test_compact_frees_exactly_the_stale_entries():
    # cells 10, 11, 12 open with D 1, 2, 3; entries 0..5 over buckets 0 and 3; stale: 1 (cell 11 has a
    # lower D now), 3 (cell 13 settled), 5 (an older D of cell 12)
    dist = np.full(20, np.inf)
    dist[10:13] = (1.0, 2.0, 3.0)
    closed = np.zeros(20, dtype=np.uint8)
    closed[13] = 1
    hnode = np.array([10, 11, 11, 13, 12, 12], dtype=np.int32)
    hg = np.array([1.0, 2.5, 2.0, 0.5, 3.0, 4.0])
    head = np.full(64, -1, dtype=np.int64)
    nxt = np.full(6, -1, dtype=np.int32)
    head[0], nxt[0], nxt[1] = 0, 1, 2  # bucket 0: 0 -> 1 -> 2
    head[3], nxt[3], nxt[4] = 3, 4, 5  # bucket 3: 3 -> 4 -> 5
    free, gone = _kernels._compact(head, nxt, hnode, hg, dist, closed)
    assert gone == 3

    def chain(e):
        out = []
        while e >= 0:
            out.append(int(e))
            e = nxt[e]
        return out

    assert chain(head[0]) == [0, 2] and chain(head[3]) == [4] and sorted(chain(free)) == [1, 3, 5]


@pytest.mark.parametrize("seed", [2])
def test_a_full_entry_pool_is_compacted_and_the_distances_stay_exact(seed, monkeypatch):
    rng = np.random.default_rng(seed)
    occ = rng.random((36, 36)) < 0.3
    free = np.argwhere(~occ)
    goal, a, b = (tuple(int(v) for v in free[i]) for i in rng.choice(len(free), 3, replace=False))
    ref = NeuralField(occ, goal, compile_above=PLAIN)
    ref.complete()
    exact = ref.distances
    calls = []
    compact = _kernels._compact
    monkeypatch.setattr(_kernels, "_compact", lambda *args: calls.append(1) or compact(*args))
    compacted = False
    for cap in range(100, 10, -1):
        f = NeuralField(occ, goal, compile_above=PLAIN)
        calls.clear()
        try:
            for start in (a, b, None):  # two lazy searches, resumed, then to exhaustion
                run_search(f, -1 if start is None else f._flat(start), cap)
                settled = f._closed.reshape(f._pshape_t)[f._inner] == 1
                d = f._dist.reshape(f._pshape_t)[f._inner]
                assert np.allclose(d[settled], exact[settled], rtol=0, atol=1e-9)
        except IndexError:  # fewer entries than open cells: too small even after compaction
            break
        assert np.array_equal(settled, np.isfinite(exact))
        compacted |= bool(calls)
    assert compacted


def test_equal_keys_pop_last_in_first_out():
    # an open corridor towards the target: every cell on the straight line has the key of the start, and
    # the one just reached is settled next, so the search settles the line and nothing else
    occ = np.zeros((1, 40), dtype=bool)
    f = NeuralField(occ, (0, 0), compile_above=PLAIN)
    r = f.path_from((0, 39))
    assert r.length == 39.0 and f.expanded == 40
    occ = np.zeros((30, 30), dtype=bool)
    f = NeuralField(occ, (0, 0), compile_above=PLAIN)
    r = f.path_from((29, 29))
    assert r.length == pytest.approx(29 * 2**0.5) and f.expanded < 29 * 4
