"""Benchmark: the neural field with cost ``time`` against the distance field (docs/planner.md, "Current-aware
costs").

    python bench/bench_time_field.py [--repeats N] [--quick]

Three tables in one list of rows:

- speed: ``NeuralField(...).path_from`` corner to corner, cost ``distance`` vs ``time``, on 1000^2 (2D) and
  100^3 (3D) with 20 % random obstacles (seed 0), in a uniform current and in a double gyre (Shadden et al.
  2005, scaled to the map; ``sim.current_models.DoubleGyre``) sampled on the grid; medians of the repeats
  after a warm-up (target: time field <= 2x the distance field);
- Zermelo: the linear shear u = k y along x, start and goal on y = 0 (:func:`zermelo_min_time`, closed form):
  the grid's time-optimal path's time (8 and 16 neighbours) against the analytic minimum (issue target 2 %),
  the straight line's time beside it;
- crossing: a jet across the straight line (a Gaussian band of current along x): arrival time of the time and
  distance plans integrated along their paths in the continuous current (target: time plan >= 15 % faster).
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.bench_planner import corner_free, tcod_path
from bench.report import Row, repeats_main
from services.geometry import crab_ground_speed
from services.planner import NeuralField
from services.planner.costs import cost_model, path_cost
from services.planner.grid import OFFSETS

NAME = "time_field"

Current = Callable[[float, float], tuple[float, float]]


# -- Zermelo's problem in a linear shear ------------------------------------------------------------


def zermelo_x(theta0: float, speed: float, k: float) -> float:
    """Downstream distance [m] of the extremal with initial heading ``theta0`` that returns to y = 0 (current
    u = k y along x, k > 0, vehicle speed ``speed``): ``X = (V/k) [ln(sec t0 + tan t0) + sec t0 tan t0]``."""
    sec, tan = 1.0 / math.cos(theta0), math.tan(theta0)
    return speed / k * (math.log(sec + tan) + sec * tan)


def zermelo_min_time(distance: float, speed: float, k: float) -> tuple[float, float]:
    """Minimum time [s] from (0, 0) to (``distance``, 0) in the current u = k y along x, and the path's
    largest y [m] (docs/planner.md derives it: heading law d(tan theta)/dt = -k, so T = 2 tan(theta0) / k
    with theta0 solving :func:`zermelo_x` = distance; y_max = (V/k)(sec theta0 - 1))."""
    lo, hi = 0.0, math.pi / 2 - 1e-12
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if zermelo_x(mid, speed, k) < distance:
            lo = mid
        else:
            hi = mid
    th = 0.5 * (lo + hi)
    return 2.0 * math.tan(th) / k, speed / k * (1.0 / math.cos(th) - 1.0)


def polyline_time(points: np.ndarray, current: Current, speed: float, sub: int = 64) -> float:
    """Time [s] to follow the polyline ``points`` [m] at ``speed`` through the water in the continuous 2D
    ``current`` (crab law, midpoint rule on ``sub`` pieces per segment); inf if a piece is not feasible."""
    total = 0.0
    for a, b in zip(points[:-1], points[1:], strict=True):
        d = b - a
        n = float(np.hypot(*d))
        if n == 0.0:
            continue
        u = d / n
        for i in range(sub):
            p = a + d * ((i + 0.5) / sub)
            cx, cy = current(float(p[0]), float(p[1]))
            g = crab_ground_speed(cx * u[0] + cy * u[1], cx * cx + cy * cy, speed)
            if not g > 0.0:
                return math.inf
            total += n / sub / g
    return total


def sampled(current: Current, shape: tuple[int, int], cell: float) -> np.ndarray:
    """``current`` sampled at the cell centres (cell i at i * cell [m])."""
    out = np.zeros(shape + (2,))
    for i in range(shape[0]):
        for j in range(shape[1]):
            out[i, j] = current(i * cell, j * cell)
    return out


def zermelo_case(distance: float = 100.0, speed: float = 1.0, k: float = 0.04, cell: float = 1.0,
                 neighbours: int = 8) -> dict[str, float]:
    """The shear case on a free grid: analytic minimum, the time field's path (its own cost and integrated in
    the continuous current) and the straight line's time, all [s]."""
    t_min, y_max = zermelo_min_time(distance, speed, k)
    nx = int(round(distance / cell)) + 1
    ny = int(math.ceil(1.5 * y_max / cell)) + 2
    shear = lambda x, y: (k * y, 0.0)  # noqa: E731
    cur = sampled(shear, (nx, ny), cell)
    field = NeuralField(np.zeros((nx, ny), bool), (nx - 1, 0), cost="time", speed=speed, current=cur,
                        cell_size=cell, neighbours=neighbours)
    r = field.path_from((0, 0))
    pts = r.path.astype(float) * cell
    return {
        "analytic": t_min,
        "field": r.total,
        "integrated": polyline_time(pts, shear, speed),
        "straight": distance / speed,
        "y_max": y_max,
    }


# -- timing --------------------------------------------------------------------------------------------------


def make_map(shape: tuple[int, ...], seed: int = 0) -> np.ndarray:
    occ = np.random.default_rng(seed).random(shape) < 0.2
    occ[(0,) * len(shape)] = occ[tuple(s - 1 for s in shape)] = False
    return occ


def gyre_field(shape: tuple[int, ...], peak: float) -> np.ndarray:
    """The double gyre of ``sim.current_models.DoubleGyre`` (epsilon = 0, steady) laid on the map's x-y
    extent (1 m cells), its horizontal speed at most ``peak`` [m/s]; zero vertical component in 3D."""
    from sim.current_models import DoubleGyre

    gyre = DoubleGyre(ndim=2, peak=peak, epsilon=0.0, length_x=float(shape[0]), length_y=float(shape[1]))
    xs, ys = np.meshgrid(2.0 * np.arange(shape[0]) / shape[0], np.arange(shape[1]) / shape[1], indexing="ij")
    u, v = gyre._nondim(xs, ys, 0.0)  # vectorised form of DoubleGyre.current_at (same scaling below)
    out = np.zeros(tuple(shape) + (len(shape),))
    hor = np.stack([shape[0] / 2.0 * u / gyre.T, shape[1] * v / gyre.T], axis=-1)
    if len(shape) == 2:
        out[...] = hor
    else:
        out[..., :2] = hor[:, :, None, :]
    return out


def timed(fn: Callable[[], object], repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


#: tcod's integer edge costs per second of move time (a 1 m move at 1 m/s costs 10,000)
TCOD_PER_SECOND = 10_000


def tcod_time_costs(occ: np.ndarray, current: np.ndarray,
                    speed: float) -> list[tuple[tuple[int, ...], np.ndarray]]:
    """The time field's directed moves as python-tcod ``CustomGraph`` edges: per neighbour offset o, an int32
    array over destinations q of ``round(TCOD_PER_SECOND * d / g)`` for the move q - o -> q (the crab law's g
    in the end cells' average current, as :mod:`services.planner.costs`), 0 where the move is not allowed
    (off the map, a corner box not free, no positive g).  ``current`` is uniform (ndim,) or grid + (ndim,)."""
    ndim = occ.ndim
    cur = np.broadcast_to(current, occ.shape + (ndim,)) if current.ndim == 1 else current
    pad = np.pad(cur, [(1, 1)] * ndim + [(0, 0)])
    edges = []
    for o in OFFSETS[ndim]:
        move = tuple(int(c) for c in o)
        src = pad[tuple(slice(1 - m, 1 - m + n) for m, n in zip(move, occ.shape, strict=True))]
        c = 0.5 * (src + cur)
        length = math.sqrt(sum(m * m for m in move))
        along = (c @ np.asarray(move, float)) / length
        rad = speed * speed - (c * c).sum(axis=-1) + along * along
        g = along + np.sqrt(np.maximum(rad, 0.0))
        ok = corner_free(occ, move) & (rad >= 0.0) & (g > 0.0)
        w = np.where(ok, np.rint(TCOD_PER_SECOND * length / np.where(ok, g, 1.0)), 0.0)
        edges.append((move, np.maximum(w, ok).astype(np.int32)))  # an allowed move costs >= 1
    return edges


def time_tcod_directed(occ: np.ndarray, start: tuple[int, ...], goal: tuple[int, ...], current: np.ndarray,
                       speed: float) -> tuple[float, np.ndarray]:
    """python-tcod's A* on the time field's own problem (:func:`tcod_time_costs`): [s] and its path.  The
    heuristic is tcod's octile in the plane scaled to the cheapest move per octile metre, so it stays
    admissible for any current (its z term unused, as in bench_planner)."""
    import tcod.path

    t0 = time.perf_counter()
    graph = tcod.path.CustomGraph(occ.shape)
    per_unit = math.inf  # cheapest cost per unit of the plane's octile distance, over every allowed move
    for move, w in tcod_time_costs(occ, current, speed):
        graph.add_edge(move, 1, cost=w)
        a, b = sorted(abs(m) for m in move[:2])
        octile = (b - a) + math.sqrt(2.0) * a
        if octile > 0 and (w > 0).any():
            per_unit = min(per_unit, float(w[w > 0].min()) / octile)
    graph.set_heuristic(cardinal=int(per_unit), diagonal=int(per_unit * math.sqrt(2.0)))
    path = tcod_path(graph, start, goal)
    return time.perf_counter() - t0, path


def settled(occ: np.ndarray, goal: tuple[int, ...], start: tuple[int, ...], **kw: object) -> int:
    """Cells the field settles for one corner-to-corner query (the work the heuristic leaves)."""
    f = NeuralField(occ, goal, **kw)  # type: ignore[arg-type]
    f.path_from(start)
    return f.expanded


def speed_rows(shape: tuple[int, ...], repeats: int) -> list[Row]:
    occ = make_map(shape)
    start, goal = (0,) * len(shape), tuple(s - 1 for s in shape)
    label = "x".join(str(s) for s in shape)
    uni = np.zeros(len(shape))
    uni[0] = 0.5
    t_dist = timed(lambda: NeuralField(occ, goal).path_from(start), repeats)
    rows = [Row(NAME, f"{label} distance field", f"{t_dist:.3f} s",
                note=f"{settled(occ, goal, start)} cells settled")]
    for name, cur in (("uniform 0.5 m/s", uni), ("double gyre 0.5 m/s", gyre_field(shape, 0.5))):
        kw = {"cost": "time", "speed": 1.0, "current": cur}
        t = timed(lambda kw=kw: NeuralField(occ, goal, **kw).path_from(start), repeats)
        rows.append(Row(NAME, f"{label} time field, {name}", f"{t:.3f} s ({t / t_dist:.2f}x)",
                        target="<= 2x distance", note=f"{settled(occ, goal, start, **kw)} cells settled"))
        rows.append(tcod_row(occ, start, goal, cur, label, name, t, repeats))
    return rows


def tcod_row(occ: np.ndarray, start: tuple[int, ...], goal: tuple[int, ...], cur: np.ndarray, label: str,
             name: str, t_field: float, repeats: int) -> Row:
    """python-tcod on the same directed problem beside the time field; its path's time (the field's own
    cost, :func:`costs.path_cost`) against the field's, which is exact (tcod's is to 1/TCOD_PER_SECOND s
    per move)."""
    what = f"{label} time, {name}: tcod CustomGraph (same problem)"
    try:
        import tcod.path  # noqa: F401
    except ImportError as exc:
        return Row(NAME, what, "skipped", note=f"tcod is not installed ({exc}); pip install -e '.[bench]'")
    ts, path = [], np.zeros((0, occ.ndim))
    for _ in range(max(1, repeats // 2)):
        dt, path = time_tcod_directed(occ, start, goal, cur, 1.0)
        ts.append(dt)
    model = cost_model("time", occ.shape, speed=1.0, current=cur)
    ours = NeuralField(occ, goal, cost="time", speed=1.0, current=cur).path_from(start).path
    t_tcod = statistics.median(ts)
    gap = path_cost(model, path) / path_cost(model, ours) - 1.0
    return Row(NAME, what, f"{t_tcod:.3f} s (field {t_field / t_tcod:.2f}x its time)",
               note=f"tcod's path time {100 * gap:+.4f} % of the field's (integer costs)")


# -- a jet across the straight line --------------------------------------------------------------------------


def jet_case(n: int = 120, speed: float = 1.0, peak: float = 0.9, width: float = 10.0) -> dict[str, float]:
    """A diagonal crossing, (0, 0) to (n-1, n-1) [1 m cells], of a jet along -x of ``peak`` [m/s] at y = n/2
    with Gaussian half-width ``width`` [m]: the straight diagonal meets it at 45 deg, against it; the time
    plan may cross it square and make its x progress outside.  Both plans' times are integrated along their
    paths in the continuous current (:func:`polyline_time`); the energy proxy of each plan (and of the
    energy plan) is its grid cost (``costs.path_cost``, docs/planner.md)."""
    yc = n / 2.0

    def jet(x: float, y: float) -> tuple[float, float]:
        return -peak * math.exp(-(((y - yc) / width) ** 2)), 0.0

    cur = sampled(jet, (n, n), 1.0)
    occ = np.zeros((n, n), bool)
    start, goal = (0, 0), (n - 1, n - 1)
    energy = cost_model("energy", (n, n), speed=speed, current=cur)
    out: dict[str, float] = {}
    for cost in ("distance", "time", "energy"):
        f = NeuralField(occ, goal, cost=cost, speed=speed, current=cur)
        path = f.path_from(start).path
        out[cost] = polyline_time(path.astype(float), jet, speed)
        out[f"{cost}_energy"] = path_cost(energy, path)
    return out


def run(repeats: int = 5, quick: bool = False) -> list[Row]:
    rows: list[Row] = []
    for shape in ((1000, 1000), (100, 100, 100)):  # corner to corner connected (seed 0); --quick: 1 repeat
        rows += speed_rows(shape, 1 if quick else repeats)
    z = zermelo_case()
    z16 = zermelo_case(neighbours=16)
    err = z["integrated"] / z["analytic"] - 1.0
    err16 = z16["integrated"] / z16["analytic"] - 1.0
    rows.append(Row(NAME, "Zermelo shear k=0.04/s, 100 m, V=1 m/s: analytic minimum",
                    f"{z['analytic']:.2f} s"))
    rows.append(Row(NAME, "Zermelo: 8-neighbour time-field path (integrated)",
                    f"{z['integrated']:.2f} s (+{100 * err:.1f} %)", target="<= 2 % above analytic"))
    rows.append(Row(NAME, "Zermelo: 16-neighbour time-field path (integrated)",
                    f"{z16['integrated']:.2f} s (+{100 * err16:.1f} %)", target="<= 2 % above analytic"))
    rows.append(Row(NAME, "Zermelo: straight line (distance plan)", f"{z['straight']:.2f} s"))
    j = jet_case()
    gain = 1.0 - j["time"] / j["distance"]
    rows.append(Row(NAME, "jet crossing: distance plan arrival", f"{j['distance']:.1f} s"))
    rows.append(Row(NAME, "jet crossing: time plan arrival", f"{j['time']:.1f} s ({100 * gain:.0f} % faster)",
                    target=">= 15 % faster"))
    for cost in ("distance", "time", "energy"):
        rows.append(Row(NAME, f"jet crossing: {cost} plan's energy proxy (arrival {j[cost]:.1f} s)",
                        f"{j[cost + '_energy']:.1f} m^3/s^2"))
    return rows


def main(argv: list[str] | None = None) -> int:
    return repeats_main(run, __doc__, argv)


if __name__ == "__main__":
    raise SystemExit(main())
