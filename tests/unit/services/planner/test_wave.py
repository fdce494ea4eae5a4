"""The numpy search of a field whose compiled kernels are being compiled elsewhere
(services/planner/wave.py; docs/planner.md, "Cold start and memory"): exact D on every cell it settles, the
open set left as the kernels expect it (a field continues in the plain or compiled form), resumed starts,
unreachable targets, and the field's choice of it only while another process compiles ``search``."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from services.planner import kernels, wave
from services.planner.field import NeuralField

PLAIN = 10**12  # compile_above: this field runs the plain kernels


@pytest.fixture
def compiling_elsewhere():
    """As during the planner service's cold start: another process compiles the goal kernels."""
    kernels.elsewhere.update(kernels.INSTEAD)
    yield
    kernels.elsewhere.difference_update(kernels.INSTEAD)


def random_map(seed: int) -> tuple[np.ndarray, list[tuple[int, ...]]]:
    rng = np.random.default_rng(seed)
    shape = (tuple(int(v) for v in rng.integers(10, 45, size=2)) if seed % 2 == 0
             else tuple(int(v) for v in rng.integers(5, 12, size=3)))
    occ = rng.random(shape) < rng.uniform(0.1, 0.4)
    free = np.argwhere(~occ)
    cells = [tuple(int(v) for v in free[i]) for i in rng.choice(len(free), size=min(4, len(free)),
                                                                 replace=False)]
    return occ, cells


def wave_search(f: NeuralField, target: tuple[int, ...] | None) -> int:
    return wave.search(f._occ_flat, f._off, f._cost, f._need, f._dist, f._closed, f._parent, f._hkey, f._hg,
                       f._hnode, f._hpos, f._hsize, f._counter, -1 if target is None else f._flat(target))


@pytest.mark.parametrize("seed", range(10))
def test_the_wave_settles_exact_distances_and_leaves_an_open_set_the_kernels_continue(seed: int) -> None:
    occ, cells = random_map(seed)
    goal, starts = cells[0], cells[1:]
    ref = NeuralField(occ, goal, compile_above=PLAIN)
    exact = ref.distances
    f = NeuralField(occ, goal, compile_above=PLAIN)
    for s in starts:  # lazy searches, each resumed from the last one's open set
        reached = wave_search(f, s)
        assert reached == int(np.isfinite(exact[s]))
        closed = f._closed.reshape(f._pshape_t)[f._inner] == 1
        d = f._dist.reshape(f._pshape_t)[f._inner]
        assert np.allclose(d[closed], exact[closed], rtol=0, atol=1e-9)
        hn = f._hnode[: f._hsize[0]]
        assert np.all(f._closed[hn] == 0) and np.all(np.isfinite(f._dist[hn]))
        assert np.array_equal(f._hpos[hn], np.arange(len(hn))) and len(set(hn.tolist())) == len(hn)
        assert np.count_nonzero(f._hpos >= 0) == len(hn)
    # the plain kernels take over from the wave's state and finish the field exactly
    f.complete()
    assert np.array_equal(np.isfinite(f.distances), np.isfinite(exact))
    assert np.allclose(f.distances[np.isfinite(exact)], exact[np.isfinite(exact)], rtol=0, atol=1e-9)


def test_the_wave_to_exhaustion_and_an_unreachable_target():
    occ = np.zeros((12, 12), dtype=bool)
    occ[:, 6] = True  # a wall: the right half is unreachable from the left
    f = NeuralField(occ, (0, 0), compile_above=PLAIN)
    assert wave_search(f, (5, 9)) == 0 and f._hsize[0] == 0  # every reachable cell settled, then 0
    assert (f._closed.reshape(f._pshape_t)[f._inner][:, :6] == 1).all()
    g = NeuralField(occ, (0, 0), compile_above=PLAIN)
    assert wave_search(g, None) == 1 and g._hsize[0] == 0
    ref = NeuralField(occ, (0, 0), compile_above=PLAIN).distances
    assert np.array_equal(g.distances, ref)  # inf on the right, the same sums on the left


def test_valid_moves_follow_the_corner_rule():
    """Per cell, the wave's valid moves are the kernels' (``_kernels.valid_table`` in 2D, the 26 boxes in
    3D) on random maps; an example: a blocked cell next to the centre rules out the two diagonals by it."""
    occ = np.zeros((3, 3), dtype=bool)
    occ[0, 1] = True
    f = NeuralField(occ, (2, 2), compile_above=PLAIN)
    bits = int(wave.valid_moves(f._occ_flat, f._off, f._need)[f._flat((1, 1))])
    table = [(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1) if (a, b) != (0, 0)]  # grid.OFFSETS order
    assert {table[m] for m in range(8) if bits >> m & 1} == {(0, -1), (0, 1), (1, -1), (1, 0), (1, 1)}
    rng = np.random.default_rng(3)
    for shape in ((15, 17), (6, 7, 5)):
        occ = rng.random(shape) < 0.35
        occ[(0,) * len(shape)] = False
        f = NeuralField(occ, (0,) * len(shape), compile_above=PLAIN)
        bits = wave.valid_moves(f._occ_flat, f._off, f._need)
        for c in np.flatnonzero(f._occ_flat == 0):
            around = sum(1 << k for k, o in enumerate(f._off) if f._occ_flat[c + o] == 0)
            want = sum(1 << m for m, nb in enumerate(f._need) if around & int(nb) == int(nb))
            assert int(bits[c]) == want, c


@pytest.mark.parametrize("shape", [(60, 70), (12, 13, 14)])
def test_a_field_searches_in_numpy_and_climbs_plain_while_its_kernels_compile_elsewhere(
        shape, compiling_elsewhere) -> None:
    rng = np.random.default_rng(7)
    occ = rng.random(shape) < 0.25
    start, goal = (0,) * len(shape), tuple(s - 1 for s in shape)
    occ[start] = occ[goal] = False
    ref = NeuralField(occ, goal, compile_above=PLAIN).path_from(start)
    before = "numba" in sys.modules
    f = NeuralField(occ, goal, compile_above=0)  # would run the compiled kernels
    r = f.path_from(start)
    assert r.reached and r.length == pytest.approx(ref.length, abs=1e-9)
    lazy = NeuralField(occ, goal, compile_above=PLAIN)
    lazy.path_from(start)
    assert f.expanded > lazy.expanded  # a Dijkstra: no heuristic, more cells than the A* settles
    assert ("numba" in sys.modules) == before  # neither form needed numba
    kernels.elsewhere.difference_update(kernels.INSTEAD)  # compiled: the kernels resume the wave's state
    assert not kernels.instead("search", f._cells, 0)


def test_only_the_goal_kernels_have_a_stand_in() -> None:
    kernels.elsewhere.add("invalidate")
    try:
        assert not kernels.instead("invalidate", 10**6)
    finally:
        kernels.elsewhere.discard("invalidate")
    assert not kernels.instead("search", 10**6)  # nothing compiling elsewhere
