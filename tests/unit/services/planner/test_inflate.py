"""Configuration space (services/planner/inflate.py): the inflated grid against a brute-force disc/ball
on random maps (2D, 3D), radius 0 the identity, incremental updates equal to a full re-inflation, every
move the field can make between free cells keeping the hull clear, and bad input refused unchanged."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from services.planner.inflate import Inflation, element, inflate, radius_cells

RADII = (0.0, 0.2, 0.5, 0.51, 0.75, 1.0, 1.3, 2.5)


def square_distance(p: np.ndarray, cell: tuple[int, ...]) -> float:
    """Euclidean distance from point ``p`` (cell units) to the closed unit square/cube of ``cell``."""
    return math.hypot(*(max(abs(x - c) - 0.5, 0.0) for x, c in zip(p, cell, strict=True)))


def brute(occ: np.ndarray, r: float, border: bool = True) -> np.ndarray:
    """Every cell whose centre lies closer than ``r`` to an obstacle square (outside = obstacle)."""
    out = occ.copy()
    n = math.ceil(r) + 1
    for c in itertools.product(*(range(s) for s in occ.shape)):
        for d in itertools.product(range(-n, n + 1), repeat=occ.ndim):
            o = tuple(a + b for a, b in zip(c, d, strict=True))
            inside = all(0 <= x < s for x, s in zip(o, occ.shape, strict=True))
            if (occ[o] if inside else border) and square_distance(np.asarray(c, float), o) < r:
                out[c] = True
    return out


@pytest.mark.parametrize("shape", [(13, 11), (7, 6, 5)])
@pytest.mark.parametrize("r", RADII)
def test_inflation_is_the_exact_disc_or_ball(shape, r):
    rng = np.random.default_rng(len(shape) * 100 + int(r * 10))
    for border in (True, False):
        occ = rng.random(shape) < 0.06
        got = inflate(occ, r, border=border)
        assert got.dtype == bool and got.shape == occ.shape
        assert np.array_equal(got, brute(occ, r, border)), (shape, r, border)


def test_radius_zero_is_the_identity_and_the_input_is_not_changed():
    rng = np.random.default_rng(3)
    for shape in ((20, 17), (6, 7, 8)):
        occ = rng.random(shape) < 0.2
        before = occ.copy()
        assert np.array_equal(inflate(occ, 0.0), occ)
        assert np.array_equal(Inflation(occ, 0.0).grid, occ)
        assert np.array_equal(occ, before)
        assert element(0.0, len(shape)).shape == (0, len(shape))


def test_element_sizes_follow_the_square_distance():
    # r just above 1/2 reaches the 4 (6) face neighbours, above sqrt(2)/2 the diagonals too
    assert len(element(0.5, 2)) == 1 and len(element(0.51, 2)) == 5 and len(element(0.71, 2)) == 9
    assert len(element(0.51, 3)) == 7 and len(element(0.71, 3)) == 19 and len(element(0.87, 3)) == 27
    e = element(2.5, 2)
    assert {tuple(x) for x in e} == {tuple(-x) for x in e}  # symmetric


@pytest.mark.parametrize("ndim", [2, 3])
@pytest.mark.parametrize("r", [0.3, 0.6, 1.4])
def test_every_field_move_between_free_cells_keeps_the_hull_clear(ndim, r):
    """The field's moves (8/26 neighbours, no corner cutting: the whole box free) between free cells of
    the configuration space keep the segment at least r from every obstacle square, not only its ends."""
    rng = np.random.default_rng(ndim * 10 + int(r * 10))
    shape = (12, 12) if ndim == 2 else (7, 7, 7)
    occ = rng.random(shape) < 0.08
    free = ~inflate(occ, r)
    obstacles = np.argwhere(occ).astype(float)
    ts = np.linspace(0.0, 1.0, 21)[:, None]
    worst = math.inf
    for c in map(tuple, np.argwhere(free)):
        for d in itertools.product((-1, 0, 1), repeat=ndim):
            if not any(d):
                continue
            box = list(itertools.product(*[(a, a + k) if k else (a,) for a, k in zip(c, d, strict=True)]))
            if not all(all(0 <= x < s for x, s in zip(b, shape, strict=True)) and free[b] for b in box):
                continue
            pts = np.asarray(c, float) + ts * np.asarray(d, float)
            gap = np.maximum(np.abs(pts[:, None, :] - obstacles[None, :, :]) - 0.5, 0.0)
            worst = min(worst, float(np.sqrt((gap ** 2).sum(axis=2)).min()))
    assert worst >= r - 1e-9, worst


@pytest.mark.parametrize("shape", [(40, 30), (12, 10, 9)])
def test_updates_re_inflate_the_neighbourhood_as_a_full_inflation_would(shape):
    rng = np.random.default_rng(sum(shape))
    occ = rng.random(shape) < 0.05
    inf = Inflation(occ, 1.7)
    grid = inf.grid  # updated in place: the planner's field holds it
    for n in (1, 3, 100):  # one cell, a few, and more than are re-inflated cell by cell
        before = grid.copy()
        cells = [tuple(int(x) for x in rng.integers(0, shape)) for _ in range(n)]
        changes = {c: bool(rng.random() < 0.5) for c in cells}
        changed, values = inf.update(changes)
        for c, b in changes.items():
            occ[c] = b
        assert inf.grid is grid and np.array_equal(grid, inflate(occ, 1.7))
        assert np.array_equal(inf.raw, occ)
        assert sorted(changed) == sorted(map(tuple, np.argwhere(before != grid).tolist()))
        assert all(grid[c] == v for c, v in zip(changed, values, strict=True))
    assert inf.update({}) == ([], [])


def test_why_blocked_names_the_nearest_obstacle_or_the_edge():
    occ = np.zeros((10, 10), dtype=bool)
    occ[5, 5] = True
    inf = Inflation(occ, 1.2)
    assert inf.why_blocked((5, 6)) == (5, 5) and inf.why_blocked((5, 5)) is None
    assert inf.why_blocked((2, 2)) is None
    edge = inf.why_blocked((0, 3))
    assert edge is not None and edge[0] == -1


@pytest.mark.parametrize("bad", [
    lambda: radius_cells(-0.1, 0.0, 1.0), lambda: radius_cells(0.2, math.nan, 1.0),
    lambda: radius_cells(0.2, 0.1, 0.0), lambda: radius_cells(math.inf, 0.0, 1.0),
    lambda: inflate(np.zeros(5, dtype=bool), 1.0), lambda: inflate(np.zeros((0, 3), dtype=bool), 1.0),
    lambda: inflate(np.zeros((4, 4)), -1.0), lambda: inflate(np.array([[np.nan, 0.0]]), 1.0),
    lambda: inflate(np.array([["a", "b"]]), 1.0),
])
def test_bad_input_is_a_clear_value_error(bad):
    with pytest.raises(ValueError) as exc:
        bad()
    assert str(exc.value)


def test_an_update_outside_the_map_changes_nothing():
    occ = np.zeros((6, 6), dtype=bool)
    inf = Inflation(occ, 1.0)
    before = inf.grid.copy()
    for cell in ((6, 0), (-1, 2), (1, 2, 3)):
        with pytest.raises(ValueError, match="outside the map"):
            inf.update({(2, 2): True, cell: True})
    assert np.array_equal(inf.grid, before) and not inf.raw.any()


def test_radius_cells_adds_radius_and_clearance_in_cells():
    assert radius_cells(0.29, 0.11, 0.25) == pytest.approx(1.6)
    assert radius_cells(0, 0, 2.0) == 0.0
