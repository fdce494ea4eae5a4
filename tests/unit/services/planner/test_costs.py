"""Directed costs of the neural field (time, energy): exact against a plain-Python directed Dijkstra, the crab
law against the controller's, infeasible moves never used, bad input refused, Zermelo's shear measured."""

import heapq
import itertools
import math

import numpy as np
import pytest

from bench.bench_time_field import polyline_time, zermelo_case, zermelo_min_time
from services.controller.compensation import feasibility
from services.geometry import crab_ground_speed
from services.planner import NeuralField, PlanningError, plan
from services.planner import costs as C
from services.planner.costs import cost_model, path_cost
from services.planner.smooth import touched_cells
from tests.unit.reference import _allowed, distance_array


def allowed16(occ: np.ndarray, a: tuple[int, ...], o: tuple[int, ...]) -> bool:
    """A move of the 16-neighbourhood: every cell its segment touches is inside and free (a unit move's
    corner box, the ICD rule; a (1, 2) move crosses 4 cells and no cell corner)."""
    b = tuple(p + q for p, q in zip(a, o, strict=True))
    if max(abs(c) for c in o) == 1:
        return _allowed(occ, a, o)
    cells = touched_cells(a, b)
    return all(0 <= c[k] < occ.shape[k] for c in cells for k in range(2)) and not any(occ[c] for c in cells)


def ground_speeds(u: tuple[float, ...], c: tuple[float, ...], v: float) -> tuple[float, float] | None:
    """(largest, controller's) over-ground speed along unit u in current c, from the controller's own law
    (compensation.feasibility); None if no positive speed is reachable."""
    top = feasibility(tuple(x * (v + 10.0 + math.hypot(*c)) for x in u), c, max_speed=v)
    if not top.feasible:
        return None
    nominal = feasibility(tuple(x * v for x in u), c, max_speed=v)
    return top.scale * (v + 10.0 + math.hypot(*c)), nominal.scale * v


def brute_cost(kind: str, u: tuple[float, ...], d: float, c: tuple[float, ...], v: float) -> float:
    sp = ground_speeds(u, c, v)
    if sp is None:
        return math.inf
    g, s = sp
    if kind == "time":
        return d / g
    w2 = sum((s * a - b) ** 2 for a, b in zip(u, c, strict=True))
    return w2 ** 1.5 * d / s


def brute_field(occ: np.ndarray, goal: tuple[int, ...], kind: str, v: float, cur: np.ndarray,
                cell: float, sixteen: bool = False) -> np.ndarray:
    """D(i) = min_j cost(i -> j) + D(j) by a plain directed Dijkstra over reversed edges (heapq)."""
    ndim = occ.ndim
    moves = [o for o in itertools.product((-1, 0, 1), repeat=ndim) if any(o)]
    if sixteen:
        moves += [o for o in itertools.product(range(-2, 3), repeat=2) if sorted(map(abs, o)) == [1, 2]]
    allowed = allowed16 if sixteen else _allowed
    uniform = cur.shape == (ndim,)
    dist = {goal: 0.0}
    heap = [(0.0, goal)]
    done: set[tuple[int, ...]] = set()
    while heap:
        dj, j = heapq.heappop(heap)
        if j in done:
            continue
        done.add(j)
        for o in moves:
            if not allowed(occ, j, o):
                continue
            i = tuple(a + b for a, b in zip(j, o, strict=True))  # the move i -> j has offset -o
            n = math.sqrt(sum(x * x for x in o))
            u = tuple(-x / n for x in o)
            c = cur if uniform else 0.5 * (cur[i] + cur[j])
            w = brute_cost(kind, u, n * cell, tuple(float(x) for x in c), v)
            if dj + w < dist.get(i, math.inf):
                dist[i] = dj + w
                heapq.heappush(heap, (dj + w, i))
    out = np.full(occ.shape, math.inf)
    for cc, d in dist.items():
        out[cc] = d
    return out


def random_case(rng: np.random.Generator, shape: tuple[int, ...], uniform: bool, v: float):
    occ = rng.random(shape) < 0.2
    goal = tuple(int(rng.integers(s)) for s in shape)
    occ[goal] = False
    ndim = len(shape)
    if uniform:
        cur = rng.normal(size=ndim) * 0.7 * v
    else:  # up to 1.6 V: some moves have no positive over-ground speed
        cur = rng.normal(size=tuple(shape) + (ndim,)) * 0.6 * v
    return occ, goal, cur


@pytest.mark.parametrize("kind", ["time", "energy"])
@pytest.mark.parametrize("shape", [(7, 9), (4, 5, 4)])
@pytest.mark.parametrize("uniform", [True, False])
def test_directed_field_equals_brute_force_dijkstra(kind, shape, uniform):
    rng = np.random.default_rng(len(shape) * 10 + uniform * 2 + (kind == "time"))
    faster = 0
    for _ in range(6):
        v, cell = float(rng.uniform(0.5, 2.0)), float(rng.uniform(0.5, 3.0))
        occ, goal, cur = random_case(rng, shape, uniform, v)
        ref = brute_field(occ, goal, kind, v, cur, cell)
        f = NeuralField(occ, goal, cost=kind, speed=v, current=cur, cell_size=cell)
        got = f.distances
        assert np.array_equal(np.isinf(got), np.isinf(ref))
        fin = np.isfinite(ref)
        np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-9, atol=1e-9)
        faster += int((np.linalg.norm(cur, axis=-1) > v).sum())
    assert uniform or faster > 0  # the fields had currents faster than V in places


@pytest.mark.parametrize("kind", ["time", "energy"])
@pytest.mark.parametrize("uniform", [True, False])
@pytest.mark.parametrize("sixteen", [False, True])
def test_lazy_queries_and_climbs_are_exact_and_feasible(kind, uniform, sixteen):
    """Goal-directed queries (the heuristic in use), on one resumed field and on fresh ones."""
    rng = np.random.default_rng(5 + uniform + 2 * sixteen)
    v = 1.0
    shapes = [(12, 10)] if sixteen else [(12, 10), (5, 6, 5)]
    for shape in shapes:
        for _ in range(3):
            occ, goal, cur = random_case(rng, shape, uniform, v)
            if uniform:
                cur = cur * 1.6  # up to ~1.6 V: some directions cannot be made good
            ref = brute_field(occ, goal, kind, v, cur, 1.0, sixteen=sixteen)
            nb = 16 if sixteen else None
            f = NeuralField(occ, goal, cost=kind, speed=v, current=cur, neighbours=nb)
            model = cost_model(kind, shape, speed=v, current=cur)
            free = [tuple(int(x) for x in c) for c in np.argwhere(~occ)]
            for k in rng.permutation(len(free))[:12]:
                s = free[k]
                fresh = NeuralField(occ, goal, cost=kind, speed=v, current=cur, neighbours=nb).path_from(s)
                for r in (f.path_from(s), fresh):
                    assert r.reached == math.isfinite(ref[s])
                    if not r.reached:
                        assert "positive over-ground speed" in r.reason
                        continue
                    assert r.cost == kind and tuple(r.path[0]) == s and tuple(r.path[-1]) == goal
                    assert r.total == pytest.approx(ref[s], rel=1e-9, abs=1e-9)
                    # the climb follows the field: its own cost is D(start), every move allowed (finite)
                    assert path_cost(model, r.path) == pytest.approx(r.total, rel=1e-9, abs=1e-9)


def test_infeasible_moves_are_never_used():
    # a 2 m/s current along +x with a 1 m/s vehicle: no move with a -x component is possible
    occ = np.zeros((8, 6), dtype=bool)
    f = NeuralField(occ, (0, 3), cost="time", speed=1.0, current=(2.0, 0.0))
    r = f.path_from((5, 3))
    assert not r.reached and "positive over-ground speed" in r.reason
    # across 1.5 m/s at 1 m/s only the +x move is possible (the diagonals' cross part is 1.06 m/s)
    f = NeuralField(occ, (7, 2), cost="time", speed=1.0, current=(1.5, 0.0))
    r = f.path_from((0, 2))
    assert r.reached and np.array_equal(np.diff(r.path, axis=0), np.tile([1, 0], (7, 1)))
    assert r.total == pytest.approx(7 / 2.5, rel=1e-12)
    assert not f.path_from((0, 3)).reached
    # 1 m/s vehicle, 1 m/s cross current at 45 deg: moves straight into it are impossible
    g = crab_ground_speed(-1.0, 1.0, 1.0)
    assert not g > 0.0


def test_distance_cost_is_the_unchanged_field():
    rng = np.random.default_rng(3)
    for shape in [(30, 25), (8, 9, 7)]:
        occ = rng.random(shape) < 0.25
        goal, start = (0,) * len(shape), tuple(s - 1 for s in shape)
        occ[goal] = occ[start] = False
        a = NeuralField(occ, goal)
        b = NeuralField(occ, goal, cost="distance", speed=1.0, current=np.ones(len(shape)))
        ra, rb = a.path_from(start), b.path_from(start)
        assert np.array_equal(ra.path, rb.path) and ra.length == rb.length == rb.total
        assert ra.cost == "distance" and ra.expanded == rb.expanded
        assert np.array_equal(a.distances, b.distances)
        ref = distance_array(occ, goal)
        np.testing.assert_allclose(np.where(np.isinf(ref), -1, a.distances), np.where(np.isinf(ref), -1, ref),
                                   rtol=0, atol=1e-9)


def test_crab_law_agrees_with_the_controllers_compensation():
    rng = np.random.default_rng(11)
    for _ in range(2000):
        ndim = int(rng.integers(2, 4))
        u = rng.normal(size=ndim)
        u /= np.linalg.norm(u)
        c = tuple(float(x) for x in rng.normal(size=ndim) * rng.uniform(0.0, 2.0))
        v = float(rng.uniform(0.2, 2.0))
        along = float(np.dot(c, u))
        g = crab_ground_speed(along, float(np.dot(c, c)), v)
        sp = ground_speeds(tuple(float(x) for x in u), c, v)
        if sp is None:
            assert not g > 1e-9
        else:
            assert g == pytest.approx(sp[0], rel=1e-9, abs=1e-9)


def test_uniform_and_sampled_uniform_current_agree():
    occ = np.zeros((15, 11), dtype=bool)
    occ[4:10, 5] = True
    cur = np.array([0.3, -0.4])
    a = NeuralField(occ, (14, 10), cost="time", speed=1.2, current=cur, cell_size=2.0).distances
    b = NeuralField(occ, (14, 10), cost="time", speed=1.2, current=np.broadcast_to(cur, (15, 11, 2)),
                    cell_size=2.0).distances
    assert np.array_equal(a, b)
    # zero current: time = distance * cell / V
    t = NeuralField(occ, (14, 10), cost="time", speed=1.2, current=(0.0, 0.0), cell_size=2.0).distances
    d = NeuralField(occ, (14, 10)).distances
    np.testing.assert_allclose(t, d * 2.0 / 1.2, rtol=1e-12)


def test_map_updates_reset_a_directed_field():
    occ = np.zeros((10, 10), dtype=bool)
    f = NeuralField(occ, (9, 9), cost="time", speed=1.0, current=(0.5, 0.2))
    before = f.path_from((0, 0)).total
    f.update([(c, c) for c in range(2, 8)], True)
    occ2 = occ.copy()
    for c in range(2, 8):
        occ2[c, c] = True
    ref = brute_field(occ2, (9, 9), "time", 1.0, np.array([0.5, 0.2]), 1.0)
    assert f.path_from((0, 0)).total == pytest.approx(ref[0, 0], rel=1e-9) and ref[0, 0] > before
    f.update([(c, c) for c in range(2, 8)], False)
    assert f.path_from((0, 0)).total == pytest.approx(before, rel=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"cost": "fastest", "speed": 1.0}, "unknown cost 'fastest'"),
        ({"cost": "time", "speed": 1.0, "current": (math.nan, 0.0)}, "non-finite"),
        ({"cost": "time", "speed": 1.0, "current": (0.1, 0.2, 0.3)}, "current has shape"),
        ({"cost": "time", "speed": 1.0, "current": np.zeros((5, 6, 2))}, "current has shape"),
        ({"cost": "energy", "speed": 0.0}, "speed must be"),
        ({"cost": "time", "speed": None}, "speed must be"),
        ({"cost": "time", "speed": 1.0, "cell_size": -1.0}, "cell_size must be"),
        ({"cost": "time", "speed": 1.0, "current": "east"}, "current"),
    ],
)
def test_bad_input_is_refused_with_a_clear_error(kwargs, match):
    occ = np.zeros((6, 5), dtype=bool)
    with pytest.raises(PlanningError, match=match):
        NeuralField(occ, (5, 4), **kwargs)
    with pytest.raises(PlanningError, match=match):
        plan(occ, (0, 0), (5, 4), **kwargs)


def test_plan_passes_the_cost_through():
    occ = np.zeros((20, 20), dtype=bool)
    r = plan(occ, (0, 0), (19, 0), cost="time", speed=1.0, current=(-0.5, 0.0), cell_size=1.0)
    assert r.reached and r.cost == "time" and r.total == pytest.approx(19 / 0.5, rel=1e-9)
    with pytest.raises(PlanningError, match="cost"):
        plan(occ, (0, 0), (19, 0), method="paper", cost="time", speed=1.0)


def zermelo_by_integration(theta0: float, v: float, k: float) -> tuple[float, float, float]:
    """Integrate Zermelo's navigation law d theta/dt = -k cos^2 theta (RK4) until y returns to 0."""
    x, y, th, t, dt = 0.0, 0.0, theta0, 0.0, 1e-3

    def f(s):
        return np.array([v * math.cos(s[2]) + k * s[1], v * math.sin(s[2]), -k * math.cos(s[2]) ** 2])

    s = np.array([x, y, th])
    while True:
        k1 = f(s)
        k2 = f(s + dt / 2 * k1)
        k3 = f(s + dt / 2 * k2)
        k4 = f(s + dt * k3)
        nxt = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if t > 1.0 and nxt[1] < 0.0:
            frac = s[1] / (s[1] - nxt[1])
            return s[0] + frac * (nxt[0] - s[0]), t + frac * dt, s[2]
        s, t = nxt, t + dt


def test_zermelo_closed_form_is_the_extremal():
    v, k, dist = 1.0, 0.04, 100.0
    t_min, _ = zermelo_min_time(dist, v, k)
    theta0 = math.atan(t_min * k / 2.0)
    x, t, _ = zermelo_by_integration(theta0, v, k)
    assert x == pytest.approx(dist, rel=1e-4) and t == pytest.approx(t_min, rel=1e-4)
    assert t_min < dist / v


def test_zermelo_grid_path_is_measured_against_the_minimum():
    z = zermelo_case()
    # the field's own cost of its path and the continuous integration along it agree (linear current)
    assert z["field"] == pytest.approx(z["integrated"], rel=1e-3)
    assert z["analytic"] < z["integrated"] < 1.05 * z["analytic"]  # 8 neighbours: measured +4.3 %
    assert z["integrated"] < 0.85 * z["straight"]
    # the straight line in this current (zero on y = 0) takes distance / V
    line = np.array([[0.0, 0.0], [100.0, 0.0]])
    assert polyline_time(line, lambda x, y: (0.04 * y, 0.0), 1.0) == pytest.approx(100.0)


@pytest.mark.parametrize("kind", ["time", "energy"])
@pytest.mark.parametrize("uniform", [True, False])
def test_sixteen_neighbours_equal_brute_force_and_never_cut_a_corner(kind, uniform):
    rng = np.random.default_rng(40 + uniform * 2 + (kind == "time"))
    for _ in range(5):
        occ, goal, cur = random_case(rng, (9, 8), uniform, 1.0)
        ref = brute_field(occ, goal, kind, 1.0, cur, 1.5, sixteen=True)
        f = NeuralField(occ, goal, cost=kind, speed=1.0, current=cur, cell_size=1.5, neighbours=16)
        got = f.distances
        assert np.array_equal(np.isinf(got), np.isinf(ref))
        fin = np.isfinite(ref)
        np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-9, atol=1e-9)
        model = cost_model(kind, occ.shape, speed=1.0, current=cur, cell_size=1.5)
        for s in [tuple(int(x) for x in c) for c in np.argwhere(np.isfinite(ref))][:10]:
            r = f.path_from(s)
            steps = np.diff(r.path, axis=0)
            assert all(allowed16(occ, tuple(int(x) for x in p), tuple(int(x) for x in o))
                       for p, o in zip(r.path[:-1], steps, strict=True))
            assert path_cost(model, r.path) == pytest.approx(ref[s], rel=1e-9, abs=1e-9)


def test_sixteen_neighbours_only_for_directed_costs_in_2d():
    with pytest.raises(PlanningError, match="needs cost 'time' or 'energy'"):
        NeuralField(np.zeros((5, 5), bool), (4, 4), neighbours=16)
    with pytest.raises(PlanningError, match="neighbours=16"):
        NeuralField(np.zeros((4, 4, 4), bool), (3, 3, 3), cost="time", speed=1.0, neighbours=16)
    with pytest.raises(PlanningError, match="neighbours=12"):
        NeuralField(np.zeros((5, 5), bool), (4, 4), cost="time", speed=1.0, neighbours=12)


def test_zermelo_sixteen_neighbours_within_two_percent():
    z = zermelo_case(neighbours=16)
    assert z["analytic"] < z["integrated"] < 1.02 * z["analytic"]  # measured +1.2 %


def field_heuristic(f: NeuralField, start: tuple[int, ...]) -> np.ndarray:
    """h of every cell for the search target ``start``, as search_directed evaluates it (the plain kernels'
    helper)."""
    from services.planner import _kernels as K

    out = np.zeros(f._shape)
    nd = len(f._shape)
    for cell in itertools.product(*[range(s) for s in f._shape]):
        d = [c - s for c, s in zip(cell, start, strict=True)] + [0] * (3 - nd)
        out[cell] = K._planes_h(d[0], d[1], d[2], f._planes)
    return out


@pytest.mark.parametrize("shape,sixteen", [((13, 11), False), ((13, 11), True), ((7, 8, 7), False)])
def test_field_heuristic_is_consistent_and_admissible(shape, sixteen):
    """In a current field (up to ~1.6 V, some moves infeasible; and a smooth rotating one, no vertical
    component in 3D) the heuristic -- the planes of the per-direction bounds d / (V + max c.u) -- never
    exceeds a move's cost (h(v) - h(u) <= w(u -> v) for every allowed move, the end-averaged current as the
    kernels) and is 0 at the target, so it is below the exact cost from the target (the field of the
    reversed current: the cost of a move in c is its reverse's in -c).  The bound is tighter than the old
    d / (V + max|c|) somewhere (a vertical move in 3D; an axis the current barely follows)."""
    rng = np.random.default_rng(40 + len(shape) + sixteen)
    ndim = len(shape)
    moves = [o for o in itertools.product((-1, 0, 1), repeat=ndim) if any(o)]
    if sixteen:
        moves += [o for o in itertools.product(range(-2, 3), repeat=2) if sorted(map(abs, o)) == [1, 2]]
    allowed = allowed16 if sixteen else _allowed
    used = tighter = 0
    for trial in range(4):
        v = 1.0
        occ, goal, cur = random_case(rng, shape, False, v)
        if trial % 2:  # smooth: a rotating current, strongest on the map's rim
            grid = np.stack(np.meshgrid(*[np.arange(s) - s / 2 for s in shape], indexing="ij"), axis=-1)
            cur = np.zeros(shape + (ndim,))
            cur[..., 0], cur[..., 1] = -grid[..., 1], grid[..., 0]
            cur *= 0.9 / np.abs(cur).max()
        nb = 16 if sixteen else None
        f = NeuralField(occ, goal, cost="time", speed=v, current=cur, neighbours=nb)
        model = cost_model("time", shape, speed=v, current=cur)
        free = [tuple(int(x) for x in c) for c in np.argwhere(~occ)]
        for k in rng.permutation(len(free))[:3]:
            start = free[k]
            h = field_heuristic(f, start)
            assert h[start] == 0.0
            old = (np.abs(np.asarray(f._table)) ** 2).sum(axis=1) ** 0.5 / (v + model.max_current)
            tighter += int(np.any(C.move_costs(model, f._table) > old * (1.0 + 1e-6)))
            # forward costs from start: the reverse of brute_field's search (reversed current, same ends)
            for a in free:
                for o in moves:
                    if not allowed(occ, a, o):
                        continue
                    b = tuple(x + y for x, y in zip(a, o, strict=True))
                    w = path_cost(model, [a, b])
                    if math.isfinite(w):
                        assert h[b] - h[a] <= w * (1.0 + 1e-12) + 1e-12, (a, b, h[b] - h[a], w)
                        used += 1
            fwd = NeuralField(occ, start, cost="time", speed=v, current=-cur, neighbours=nb)
            exact = fwd.distances  # cost start -> x in cur = cost x -> start in -cur, reversed path
            fin = np.isfinite(exact)
            assert np.all(h[fin] <= exact[fin] * (1.0 + 1e-12) + 1e-12)
    assert used > 0 and tighter > 0
