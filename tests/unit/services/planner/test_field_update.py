"""Blocking cells of a solved field (``NeuralField.update`` -> kernel ``invalidate``; docs/planner.md,
"Incremental updates"): an affected cell with a valid equal-cost move to a settled cell keeps its D and its
subtree, any other is unsettled; every D left settled is exact (against the reference Dijkstra), the
settled set stays closed under ``parent``, plain and compiled forms agree cell for cell."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.planner.field import TIE_CAP, TIE_EPS, NeuralField
from tests.unit.reference import distance_array

FORMS = {"plain": 10**12, "compiled": 0}  # compile_above


def flat_state(f: NeuralField) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return f._closed.copy(), f._dist.copy(), f._parent.copy()


def ties(f: NeuralField, v: float, d: float) -> bool:
    """The kernel's tie: v gives D = d (within TIE_EPS below TIE_CAP, else equal)."""
    if d < TIE_CAP[f._ndim]:
        return abs(v - d) <= TIE_EPS * max(1.0, d)
    return v == d


def valid(occ: np.ndarray, f: NeuralField, c: int, m: int) -> bool:
    """Move m from flat cell c is allowed (no corner cutting) on the flat padded occupancy ``occ``."""
    bits = int(f._need[m])
    return all(occ[c + int(f._off[k])] == 0 for k in range(len(f._off)) if bits >> k & 1)


def old_rule(f: NeuralField, before: tuple[np.ndarray, ...], occ: np.ndarray) -> set[int]:
    """What the kernel unsettled before ties were used: every settled cell whose parent move is invalid on
    ``occ`` (or which is blocked) and all its descendants."""
    closed, _, parent = before
    todo = [c for c in np.flatnonzero(closed == 1).tolist()
            if occ[c] or (parent[c] >= 0 and not valid(occ, f, c, int(parent[c])))]
    out = set(todo)
    children: dict[int, list[int]] = {}
    for c in np.flatnonzero(closed == 1).tolist():
        if parent[c] >= 0:
            children.setdefault(c + int(f._off[parent[c]]), []).append(c)
    while todo:
        c = todo.pop()
        for u in children.get(c, []):
            if u not in out:
                out.add(u)
                todo.append(u)
    return out


def flat_reference(f: NeuralField, occ_grid: np.ndarray) -> np.ndarray:
    """The reference Dijkstra's D on the field's flat padded layout (inf on the padding)."""
    ref = np.full(f._pshape_t, math.inf)
    ref[f._inner] = distance_array(occ_grid, f._goal)
    return ref.reshape(-1)


def check_settled(f: NeuralField, ref: np.ndarray) -> None:
    """Every settled D equals the reference; every settled cell but the goal has a valid parent move to a
    settled cell whose D plus the move's cost is its D (the same float)."""
    closed, dist, parent = flat_state(f)
    occ = f._occ_flat
    g = f._flat(f._goal)
    for c in np.flatnonzero(closed == 1).tolist():
        assert dist[c] == pytest.approx(ref[c], rel=1e-9, abs=0), c
        if c == g:
            continue
        m = int(parent[c])
        assert m >= 0 and valid(occ, f, c, m)
        j = c + int(f._off[m])
        assert closed[j] == 1 and ties(f, dist[j] + f._cost[m], dist[c])


def changed_cells(before: tuple[np.ndarray, ...], ref: np.ndarray) -> set[int]:
    """The cells settled before whose D the change raised (or made inf)."""
    closed, dist, _ = before
    s = np.flatnonzero(closed == 1)
    same = np.isclose(ref[s], dist[s], rtol=1e-9, atol=0) & np.isfinite(ref[s])
    return set(s[~same].tolist())


def block(f: NeuralField, cells: list[tuple[int, ...]]) -> tuple[set[int], set[int], set[int]]:
    """Block ``cells``; returns (cells the update unsettled, cells whose D changed, the old rule's set)."""
    before = flat_state(f)
    occ = f._occ_flat.copy()
    for c in cells:
        occ[f._flat(c)] = 1
    rule = old_rule(f, before, occ)
    f.update(cells, True)
    grid = f.occupancy
    ref = flat_reference(f, grid)
    check_settled(f, ref)
    lost = set(np.flatnonzero((before[0] == 1) & (f._closed != 1)).tolist())
    for c in lost:  # maximal: no cell unsettled that a settled neighbour gives its old D (the same float)
        assert occ[c] or not any(
            f._closed[j] == 1 and valid(occ, f, c, m) and ties(f, f._dist[j] + f._cost[m], before[1][c])
            for m, j in ((m, c + int(f._off[m])) for m in range(len(f._off)))), c
    return lost, changed_cells(before, ref), rule


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("ndim", [2, 3])
def test_a_cell_with_an_equal_cost_neighbour_keeps_its_d_and_its_subtree(form: str, ndim: int) -> None:
    shape = (12,) * 2 if ndim == 2 else (7,) * 3
    occ = np.zeros(shape, dtype=bool)
    f = NeuralField(occ, (0,) * ndim, compile_above=FORMS[form])
    f.complete()
    closed, dist, parent = flat_state(f)
    off = f._off
    g = f._flat(f._goal)
    kids: dict[int, int] = {}
    for c in np.flatnonzero(closed == 1).tolist():
        if parent[c] >= 0:
            p = c + int(off[parent[c]])
            kids[p] = kids.get(p, 0) + 1

    def tie(c: int, p: int) -> bool:  # another settled neighbour than p gives D exactly
        return any(c + int(off[m]) != p and valid(f._occ_flat, f, c, m)
                   and dist[c + int(off[m])] + f._cost[m] == dist[c] for m in range(len(off)))

    # a cell with a subtree, whose parent (not the goal) has an equal-cost alternative for it
    c = next(c for c in sorted(kids, key=lambda c: -kids[c]) if c != g
             and c + int(off[parent[c]]) != g and tie(c, c + int(off[parent[c]])))
    p = c + int(off[parent[c]])
    cell = tuple(int(v) for v in f._unflat(np.array([p]))[0])
    lost, changed, rule = block(f, [cell])
    assert f._closed[c] == 1 and f._dist[c] == dist[c]  # kept, same D, re-parented
    assert c + int(off[f._parent[c]]) != p
    assert c in rule and len(lost) < len(rule)  # the old rule unsettled it and its subtree
    assert lost == changed | {p}  # only what changed (the blocked cell itself included)
    assert f.path_from(tuple(s - 1 for s in shape)).reached
    f.complete()
    ref = flat_reference(f, f.occupancy)
    assert np.allclose(f._dist[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-9, atol=0)


@pytest.mark.parametrize("form", FORMS)
def test_a_cell_without_an_equal_cost_neighbour_is_unsettled_with_its_subtree(form: str) -> None:
    # a wall at x = 4 with gaps at y = 4 and y = 0; the goal left of it: blocking the gap at y = 4 makes
    # every cell right of the wall that went through it take the other gap
    occ = np.zeros((9, 9), dtype=bool)
    occ[4, :] = True
    occ[4, 4] = occ[4, 0] = False
    f = NeuralField(occ, (0, 4), compile_above=FORMS[form])
    f.complete()
    d_before = f.distance((7, 4))
    lost, changed, rule = block(f, [(4, 4)])
    assert f._closed[f._flat((7, 4))] == 0 and f._closed[f._flat((5, 4))] == 0
    assert changed and lost == changed | {f._flat((4, 4))} and lost <= rule
    assert f.path_from((7, 4)).length > d_before
    ref = distance_array(f.occupancy, (0, 4))
    assert f.distance((7, 4)) == pytest.approx(ref[7, 4], rel=1e-9)


def tie_rich(seed: int) -> tuple[np.ndarray, np.random.Generator]:
    """Seeds 0-7: 0-8 % random obstacles (2D for even seeds, 3D for odd); 8-11: a few rectangles on open
    water (2D), where whole regions of the affected set keep their D."""
    rng = np.random.default_rng(seed)
    if seed >= 8:
        occ = np.zeros((int(rng.integers(30, 45)), int(rng.integers(30, 45))), dtype=bool)
        for _ in range(5):
            x, y = (int(rng.integers(2, s - 6)) for s in occ.shape)
            occ[x:x + int(rng.integers(2, 9)), y:y + int(rng.integers(2, 9))] = True
        return occ, rng
    shape = (int(rng.integers(20, 36)), int(rng.integers(20, 36))) if seed % 2 == 0 \
        else tuple(int(v) for v in rng.integers(6, 10, size=3))
    return rng.random(shape) < rng.uniform(0.0, 0.08), rng


@pytest.mark.parametrize("seed", range(12))
def test_random_tie_rich_maps_keep_only_exact_d_in_both_forms(seed: int) -> None:
    """Sparse maps (0-8 % obstacles, or a few rectangles: many equal-cost paths), complete and partial
    fields, rounds of cells blocked on and off the path: after each, every settled D is exact and closed
    under ``parent``, no cell is unsettled that a settled neighbour gives its D, the old rule's set is a
    superset, on a complete field exactly the cells whose D changed are
    unsettled, both forms leave the same state, and the re-plans and the completed field equal the
    reference."""
    occ, rng = tie_rich(seed)
    free = np.argwhere(~occ)
    goal = tuple(int(v) for v in free[0])
    start = tuple(int(v) for v in free[-1])
    fields = {k: NeuralField(occ, goal, compile_above=v) for k, v in FORMS.items()}
    for f in fields.values():
        if seed % 4 < 2:
            f.complete()
        else:
            f.path_from(start)
    for _ in range(4):
        path = fields["plain"].path_from(start).path
        inner = [tuple(int(v) for v in c) for c in path[1:-1]]
        pick = [inner[i] for i in rng.choice(len(inner), size=min(2, len(inner)), replace=False)] \
            if inner else []
        pick += [tuple(int(rng.integers(s)) for s in occ.shape) for _ in range(2)]
        pick = [c for c in pick if c not in (goal, start)]
        if not pick:
            continue
        complete = fields["plain"].is_complete
        out = {k: block(f, pick) for k, f in fields.items()}
        lost, changed, rule = out["plain"]
        assert out["compiled"] == out["plain"]
        assert np.array_equal(fields["plain"]._closed, fields["compiled"]._closed)
        assert changed <= lost <= rule
        if complete:
            assert lost == changed
        ref = distance_array(fields["plain"].occupancy, goal)
        for f in fields.values():
            r = f.path_from(start)
            assert r.reached == math.isfinite(ref[start])
            if r.reached:
                assert r.length == pytest.approx(ref[start], rel=1e-9)
    for f in fields.values():
        f.complete()
        d = f.distances
        fin = np.isfinite(ref)
        assert np.array_equal(np.isfinite(d), fin) and np.allclose(d[fin], ref[fin], rtol=1e-9, atol=0)


def first_round(f: NeuralField, rng: np.random.Generator) -> list[tuple[int, ...]]:
    occ = f.occupancy
    free = np.argwhere(~occ)
    path = f.path_from(tuple(int(v) for v in free[-1])).path
    inner = [tuple(int(v) for v in c) for c in path[1:-1]]
    return [inner[i] for i in rng.choice(len(inner), size=2, replace=False)] \
        + [tuple(int(rng.integers(s)) for s in occ.shape) for _ in range(2)]


@pytest.mark.parametrize("form", FORMS)
def test_sums_that_differ_in_the_last_bits_tie_below_the_cap_and_only_exactly_above(
        form: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """On a sparse map some cells' other equal-length path sums to a float a few units in the last place
    off: below TIE_CAP they keep their D (re-parented within TIE_EPS) and only the changed cells are
    unsettled; with the cap at 0 (exact equality only) they are unsettled too, and every D is still exact."""
    for cap in (None, 0.0):
        if cap is not None:
            monkeypatch.setitem(TIE_CAP, 2, cap)
        occ, rng = tie_rich(0)
        f = NeuralField(occ, tuple(int(v) for v in np.argwhere(~occ)[0]), compile_above=FORMS[form])
        f.complete()
        before = flat_state(f)
        lost, changed, rule = block(f, [c for c in first_round(f, rng) if c != f.goal])
        closed, dist, parent = flat_state(f)
        loose = [c for c in np.flatnonzero((before[0] == 1) & (closed == 1) & (parent != before[2])).tolist()
                 if dist[c + int(f._off[parent[c]])] + f._cost[parent[c]] != dist[c]]
        if cap is None:
            assert lost == changed and loose
        else:
            assert changed < lost <= rule and not loose


@pytest.mark.parametrize("seed", [0, 1, 8])
def test_a_field_the_numpy_search_settled_keeps_exact_d_when_blocked(seed: int) -> None:
    """The cold start's numpy search (services/planner/wave.py) leaves the kernels' state, parents included:
    blocking cells of a field it settled keeps only exact D, and the re-plan equals the reference."""
    from services.planner import wave

    occ, rng = tie_rich(seed)
    free = np.argwhere(~occ)
    goal, start = tuple(int(v) for v in free[0]), tuple(int(v) for v in free[-1])
    f = NeuralField(occ, goal, compile_above=FORMS["plain"])
    wave.search(f._occ_flat, f._off, f._cost, f._need, f._dist, f._closed, f._parent, f._hkey, f._hg,
                f._hnode, f._hpos, f._hsize, f._counter, -1)
    f._complete = True
    path = f.path_from(start).path
    pick = [tuple(int(v) for v in path[len(path) // 2])]
    lost, changed, rule = block(f, pick)
    assert changed <= lost <= rule and lost == changed
    ref = distance_array(f.occupancy, goal)
    r = f.path_from(start)
    assert r.reached == math.isfinite(ref[start])
    if r.reached:
        assert r.length == pytest.approx(ref[start], rel=1e-9)
