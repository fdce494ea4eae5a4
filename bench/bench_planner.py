"""Benchmark: plan() (default method ``field``) against grid planners of other libraries, same maps, same
process; every anchor says whether it solves the same problem as plan().

    python bench/bench_planner.py [--repeats N] [--seed S] [--quick]

plan() moves to the 8 (2D) / 26 (3D) neighbours at their Euclidean length and never cuts a corner
(docs/ICD.md).
The anchors (docs/performance.md, "The planner's yardsticks"):

- ``tcod exact`` — python-tcod's ``CustomGraph`` with one edge rule per neighbour, integer costs
  10000 / 14142 / 17321 and, per edge, a cost array that is 0 at every destination whose corner box is not
  free: **the same problem**. A* with tcod's octile heuristic in the plane (admissible; in 3D without the z
  term, which tcod adds as a separate per-layer cost that over-estimates the 3D diagonals). Its path's length
  is compared with plan()'s.
- ``MCP`` (scikit-image ``MCP_Geometric``) — **an easier problem**: it cuts corners (a diagonal move needs
  only its destination free), so its paths are shorter than the exact optimum; its lengths are reported, not
  compared.  plan()'s solver is also timed on MCP's own problem (``corner_cutting_field``: the same kernels
  with the corner rule replaced by "the destination is free"; its length equals MCP's): the like-for-like row.
- ``pyastar2d`` (C++ A*, 2D only) — **a still easier problem**: it cuts corners and a diagonal move costs 1
  like a straight one (weights are per destination cell), so it minimises the number of moves, not the
  length (on an empty map its path to a cell 10 cells away zig-zags, 10.83 cells long); no planner here
  solves exactly its problem, so its ratios compare different problems.

Maps: 20 % random obstacles (fixed seed; start and goal corners kept free), corner to corner: 2D 1000², 2000²,
4000²; 3D 100³ and 300 × 300 × 60; the Moving AI ``arena`` map's 130 scenarios and the large Moving AI game
map ``orz900d`` (1491 × 656), 40 scenarios whose optima tcod's exact graph computed
(tests/data/movingai, ``make_scen.py``: the same move rules, their optimal lengths checked). Times are
medians over the repeats after a warm-up, the planners interleaved; numba's compilation / cache load is timed
separately. plan()'s length is checked against a full exact field (``NeuralField.complete()``) to 1e-9. An
anchor that does not import is one ``skipped`` row (``pip install -e '.[bench]'``).
"""

from __future__ import annotations

import argparse
import importlib
import itertools
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.report import Row, rows_table
from protocol.mapfile import load_map, load_scenarios
from services.planner import NeuralField, kernels, plan
from services.planner.field import BufferPool
from services.planner.grid import OFFSETS

NAME = "planner"
MOVINGAI_DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "movingai"
#: the Moving AI maps benchmarked (tests/data/movingai): the small arena, and orz900d, a large game map
MOVINGAI = ("arena", "orz900d")

Cell = tuple[int, ...]


def make_map(shape: tuple[int, ...], seed: int) -> tuple[np.ndarray, Cell, Cell]:
    occ = np.random.default_rng(seed).random(shape) < 0.2
    start, goal = (0,) * len(shape), tuple(s - 1 for s in shape)
    occ[start] = occ[goal] = False
    return occ, start, goal


def path_length(path: np.ndarray) -> float:
    d = np.diff(np.asarray(path, dtype=float), axis=0)
    return float(np.sqrt((d * d).sum(axis=1)).sum())


def time_mcp(occ: np.ndarray, start: Cell, goal: Cell) -> tuple[float, float]:
    from skimage.graph import MCP_Geometric

    t0 = time.perf_counter()
    mcp = MCP_Geometric(np.where(occ, np.inf, 1.0), fully_connected=True)
    costs, _ = mcp.find_costs([start], [goal])
    mcp.traceback(goal)
    return time.perf_counter() - t0, float(costs[goal])


#: integer edge costs of the exact tcod graph, per number of changed coordinates (1, sqrt 2, sqrt 3)
TCOD_COSTS = (0, 10000, 14142, 17321)


def corner_free(occ: np.ndarray, move: Cell) -> np.ndarray:
    """For each destination q: True iff the move ``q - move -> q`` stays on the map with its whole corner
    box free (the ICD's rule: every cell ``q - move + k``, each component of k 0 or equal to move's)."""
    pad = np.pad(~occ, 1, constant_values=False)
    ok = np.ones(occ.shape, dtype=bool)
    for k in itertools.product(*[(0, c) if c else (0,) for c in move]):
        ok &= pad[tuple(slice(1 - m + c, 1 - m + c + n) for m, c, n in zip(move, k, occ.shape, strict=True))]
    return ok


def time_tcod_exact(occ: np.ndarray, start: Cell, goal: Cell) -> tuple[float, float]:
    import tcod.path

    t0 = time.perf_counter()
    graph = tcod.path.CustomGraph(occ.shape)
    for o in OFFSETS[occ.ndim]:
        move = tuple(int(c) for c in o)
        graph.add_edge(move, TCOD_COSTS[sum(map(abs, move))], cost=corner_free(occ, move).astype(np.int32))
    graph.set_heuristic(cardinal=TCOD_COSTS[1], diagonal=TCOD_COSTS[2])
    path = tcod_path(graph, start, goal)
    return time.perf_counter() - t0, path_length(path)


def tcod_path(graph: Any, start: Cell, goal: Cell) -> np.ndarray:
    """tcod's A* over ``graph`` (a ``CustomGraph`` and its heuristic) from ``start`` to ``goal``."""
    import tcod.path

    pf = tcod.path.Pathfinder(graph)
    pf.add_root(start)
    pf.resolve(goal)
    path = pf.path_to(goal)
    if len(path) == 0 or tuple(path[-1]) != tuple(goal):
        raise AssertionError("tcod found no path")
    return np.asarray(path)


def time_pyastar2d(occ: np.ndarray, start: Cell, goal: Cell) -> tuple[float, float]:
    import pyastar2d

    t0 = time.perf_counter()
    path = pyastar2d.astar_path(np.where(occ, np.inf, 1.0).astype(np.float32), start, goal,
                                allow_diagonal=True)
    dt = time.perf_counter() - t0
    if path is None:
        raise AssertionError("pyastar2d found no path")
    return dt, path_length(path)


@dataclass(frozen=True, slots=True)
class Anchor:
    """A yardstick: its short name (in the ratio rows), what it is, the module it needs, the distribution that
    installs it, its timer, whether it solves plan()'s problem, the dimensions it plans in and the targets of
    plan()'s time ratio to it (by dimension)."""

    short: str
    label: str
    module: str
    dist: str
    timer: Callable[[np.ndarray, Cell, Cell], tuple[float, float]]
    problem: str  # "same problem", or how the anchor's problem is easier
    dims: tuple[int, ...]
    ratio_target: dict[int, str]

    @property
    def same_problem(self) -> bool:
        return self.problem == SAME


SAME = "same problem"
CUTS = "easier problem: cuts corners"
#: pyastar2d's problem (its weights are per destination cell, whatever the move's direction)
FEWEST_MOVES = "easier problem: cuts corners, a diagonal move costs 1: fewest moves, not shortest"

ANCHORS = (
    Anchor("tcod", "tcod CustomGraph, no corner cutting", "tcod.path", "tcod", time_tcod_exact, SAME, (2, 3),
           {2: "<= 0.1", 3: "<= 0.1"}),
    Anchor("pyastar2d", "pyastar2d A*", "pyastar2d", "pyastar2d", time_pyastar2d, FEWEST_MOVES, (2,),
           {2: "<= 1.0"}),
    Anchor("MCP", "skimage MCP_Geometric", "skimage.graph", "scikit-image", time_mcp, CUTS, (2, 3),
           {2: "<= 0.05", 3: "<= 0.02"}),
)


def corner_cutting_field(occ: np.ndarray, goal: Cell, pool: BufferPool | None = None) -> NeuralField:
    """plan()'s solver (the same kernels, moves and costs) on MCP's problem: a move needs only its destination
    free.  Not a planner option (docs/ICD.md: no corner cutting); the benchmark's like-for-like timing
    against the corner-cutting anchors, which swaps the field's corner-rule tables for "own bit only"."""
    f = NeuralField(occ, goal, pool=pool)
    own = (np.int64(1) << np.arange(len(f._off), dtype=np.int64)).astype(f._need.dtype)
    f._need = own
    if len(f._off) == 8:
        f._vtab = np.arange(256, dtype=f._vtab.dtype)  # every free neighbour is a valid move
    f._state = (*f._state[:3], own, *f._state[4:])
    return f


def time_corner_cutting(occ: np.ndarray, start: Cell, goal: Cell,
                        pool: BufferPool) -> tuple[float, float, int]:
    """(time [s], length [cells], cells settled) of plan()'s solver on the corner-cutting problem (field built
    and climbed, as plan() does)."""
    t0 = time.perf_counter()
    f = corner_cutting_field(occ, goal, pool)
    r = f.path_from(start)
    dt = time.perf_counter() - t0
    if not r.reached:
        raise AssertionError("the corner-cutting solve found no path")
    return dt, r.length, f.expanded


def available(anchors: tuple[Anchor, ...] = ANCHORS) -> tuple[list[Anchor], list[Row]]:
    """The anchors that import, and one ``skipped`` row for each that does not."""
    ok, skipped = [], []
    for a in anchors:
        try:
            importlib.import_module(a.module)
        except ImportError as exc:
            skipped.append(Row(NAME, f"{a.label} (anchor)", "skipped",
                               note=f"{a.dist} is not installed ({type(exc).__name__}: {exc}); "
                                    "pip install -e '.[bench]'"))
        else:
            ok.append(a)
    return ok, skipped


SHAPES: tuple[tuple[int, ...], ...] = ((1000, 1000), (2000, 2000), (4000, 4000), (100, 100, 100),
                                       (300, 300, 60))
QUICK_SHAPES: tuple[tuple[int, ...], ...] = ((1000, 1000), (100, 100, 100))


def _repeats(shape: tuple[int, ...], repeats: int) -> int:
    """Fewer repeats on the large maps (each run of an anchor there takes seconds)."""
    cells = int(np.prod(shape))
    if cells > 4_000_000:
        return max(1, repeats // 3)
    return max(1, repeats // 2) if cells > 2_000_000 else repeats


def bench_map(occ: np.ndarray, start: Cell, goal: Cell, name: str, anchors: list[Anchor], repeats: int,
              pool: BufferPool, log: Callable[[str], None]) -> list[Row]:
    mine = [a for a in anchors if occ.ndim in a.dims]
    r = plan(occ, start, goal, pool=pool)
    tp: list[float] = []
    tc: list[float] = []
    ta: dict[str, list[float]] = {a.short: [] for a in mine}
    lengths: dict[str, float] = {}
    for _ in range(repeats):  # interleaved, so that load from other processes hits all alike
        t = time.perf_counter()
        r = plan(occ, start, goal, pool=pool)
        tp.append(time.perf_counter() - t)
        dt, cut_length, cut_settled = time_corner_cutting(occ, start, goal, pool)
        tc.append(dt)
        for a in mine:
            dt, lengths[a.short] = a.timer(occ, start, goal)
            ta[a.short].append(dt)
    f = NeuralField(occ, goal, pool=pool)
    f.path_from(start)
    settled = f.expanded
    f.complete()
    exact = f.distance(start)
    del f
    assert abs(r.length - exact) <= 1e-9 * exact, (r.length, exact)
    mp = statistics.median(tp)
    mc = statistics.median(tc)
    med = {k: statistics.median(v) for k, v in ta.items()}
    rows = [Row(NAME, f"plan() {name}, 20 % obstacles, corner to corner", mp, "s")]
    rows += [Row(NAME, f"{a.label} {name}", med[a.short], "s", note=a.problem) for a in mine]
    rows += [Row(NAME, f"ratio plan() / {a.short} {name}", mp / med[a.short], "", a.ratio_target[occ.ndim],
                 note=a.problem) for a in mine]
    rows.append(Row(NAME, f"path length {name}: plan() (exact, no corner cutting)", r.length, "cells"))
    rows += corner_cutting_rows(name, mc, cut_length, cut_settled, settled, mine, med, lengths)
    for a in mine:
        same = ("equal to plan()'s" if abs(lengths[a.short] - r.length) <= 1e-9 * r.length
                else f"{lengths[a.short] - r.length:+.3f} cells vs plan()")
        rows.append(Row(NAME, f"path length {name}: {a.short}", lengths[a.short], "cells",
                        note=f"{a.problem}; {same}"))
    log(f"{name}: plan() {mp:.4f} s, " + ", ".join(f"{k} {v:.4f} s" for k, v in med.items())
        + f"; lengths {r.length:.3f} / " + " / ".join(f"{k} {v:.3f}" for k, v in lengths.items()))
    return rows


def corner_cutting_rows(name: str, t: float, length: float, settled: int, exact_settled: int,
                        anchors: list[Anchor], med: dict[str, float], lengths: dict[str, float]) -> list[Row]:
    """The solver on MCP's corner-cutting problem: its time, the cells it settles against the exact
    problem's, and its ratio to each corner-cutting anchor (like for like with MCP: the same length)."""
    rows = [Row(NAME, f"plan()'s solver on the corner-cutting problem {name}", t, "s",
                note=f"length {length:.3f} cells; {settled:,} cells settled against {exact_settled:,} "
                     "without corner cutting")]
    for a in anchors:
        if a.same_problem:
            continue
        same = abs(lengths[a.short] - length) <= 1e-9 * length
        if a.problem == CUTS and not same:
            raise AssertionError(f"{a.short} {lengths[a.short]} != corner-cutting solver {length}")
        rows.append(Row(NAME, f"ratio corner-cutting solver / {a.short} {name}", t / med[a.short], "",
                        note="same problem: equal lengths" if same else a.problem))
    return rows


def bench_field(occ: np.ndarray, start: Cell, goal: Cell, name: str, repeats: int, pool: BufferPool,
                log: Callable[[str], None]) -> list[Row]:
    """The field's properties on a solved map (issue 19): a re-plan from a drifted cell (a settled cell 3
    cells off the path's middle: the climb alone), and a 10-cell change (10 free cells of the path's middle
    third blocked: ``update`` + the re-plan from the start) against a fresh ``plan()``, interleaved."""
    t_climb, t_upd, t_fresh, n_lost, n_again = [], [], [], [], []
    for _ in range(repeats):
        f = NeuralField(occ, goal, pool=pool)
        r = f.path_from(start)
        mid = r.path[len(r.path) // 2]
        near = (tuple(int(v) for v in mid + d) for d in itertools.product((3, -3, 0), repeat=2))
        inside = (c for c in near if all(0 <= v < n for v, n in zip(c, occ.shape, strict=True)))
        drift = next(c for c in inside if not occ[c] and f._closed[f._flat(c)] == 1)
        t = time.perf_counter()
        f.path_from(drift)
        t_climb.append(time.perf_counter() - t)
        third = r.path[len(r.path) // 3: 2 * len(r.path) // 3]
        cells = [tuple(int(v) for v in c) for c in third[:: max(1, len(third) // 10)][:10]]
        settled = int(np.count_nonzero(f._closed == 1))
        t = time.perf_counter()
        f.update(cells, True)
        t_mid = time.perf_counter()
        n_lost.append(settled - int(np.count_nonzero(f._closed == 1)))  # not timed
        before = f.expanded
        t_re = time.perf_counter()
        r2 = f.path_from(start)
        t_upd.append(time.perf_counter() - t_re + t_mid - t)
        n_again.append(f.expanded - before)
        del f
        occ2 = occ.copy()
        for c in cells:
            occ2[c] = True
        t = time.perf_counter()
        r3 = plan(occ2, start, goal, pool=pool)
        t_fresh.append(time.perf_counter() - t)
        assert abs(r2.length - r3.length) <= 1e-9 * r3.length, (r2.length, r3.length)
    climb, upd, fresh = (statistics.median(v) for v in (t_climb, t_upd, t_fresh))
    log(f"{name} field: climb from a drifted cell {climb * 1e3:.3f} ms, 10-cell update + re-plan "
        f"{upd * 1e3:.1f} ms ({n_lost[0]} cells unsettled, {n_again[0]} settled again), fresh plan "
        f"{fresh * 1e3:.1f} ms")
    return [
        Row(NAME, f"re-plan from a drifted cell on a solved {name} field (the climb)", climb * 1e3, "ms",
            "<= 1", note="a settled cell 3 cells off the path"),
        Row(NAME, f"10 cells blocked on the path of a solved {name} field: update + re-plan", upd * 1e3,
            "ms"),
        Row(NAME, f"ratio 10-cell update + re-plan / fresh plan() {name}", upd / fresh, "", "<= 0.1",
            note=f"fresh plan() {fresh * 1e3:.1f} ms on the changed map; same length"),
        Row(NAME, f"cells the 10-cell update unsettles on the solved {name} field", n_lost[0], "cells",
            note="a settled cell keeps its D if a valid equal-cost move reaches a settled cell"),
        Row(NAME, f"cells the re-plan after the 10-cell update settles {name}", n_again[0], "cells"),
    ]


def bench_arena(anchors: list[Anchor], repeats: int, log: Callable[[str], None]) -> list[Row]:
    """All 130 scenarios of Moving AI's arena map, the total time per planner (median over the repeats).

    The map (49², 2,401 cells) is below ``compile_above``, so ``plan()``'s default runs the plain (pure
    Python) kernels there; the rows compared with the anchors run the compiled kernels
    (``compile_above=0``, warmed up first): the benchmark measures the kernels. The default form is one
    informational row beside them."""
    return bench_movingai("arena", anchors, repeats, log)


def bench_movingai(name: str, anchors: list[Anchor], repeats: int, log: Callable[[str], None]) -> list[Row]:
    """Every scenario of the Moving AI map ``name`` (``tests/data/movingai/NAME.map`` and its ``.scen``), the
    total time per planner (median over the repeats), plan() on the compiled kernels (``compile_above=0``;
    on a map below the default ``compile_above`` the default form is one informational row beside them) and
    each length checked against the scenario's optimum.  ``orz900d`` (1491 × 656, Dragon Age: Origins) is
    the large game map: its scenarios' optima come from tcod's exact graph (tests/data/movingai/README.md)."""
    occ = load_map(MOVINGAI_DATA / f"{name}.map")
    scen = load_scenarios(MOVINGAI_DATA / f"{name}.map.scen")
    small = occ.size <= kernels.DEFAULT_COMPILE_ABOVE
    mine = [a for a in anchors if 2 in a.dims]
    totals: dict[str, list[float]] = {"plan()": [], **({"default": []} if small else {}),
                                      **{a.short: [] for a in mine}}
    worst = 0.0
    pool = BufferPool()
    plan(occ, scen[0].start, scen[0].goal, compile_above=0, pool=pool)  # warm-up: compiled, buffers pooled
    for _ in range(max(1, repeats)):
        t_a = dict.fromkeys(totals, 0.0)
        for s in scen:
            t = time.perf_counter()
            r = plan(occ, s.start, s.goal, compile_above=0, pool=pool)
            t_a["plan()"] += time.perf_counter() - t
            worst = max(worst, abs(r.length - s.optimal_length))
            if small:
                t = time.perf_counter()
                r = plan(occ, s.start, s.goal)
                t_a["default"] += time.perf_counter() - t
                worst = max(worst, abs(r.length - s.optimal_length))
            for a in mine:
                t_a[a.short] += a.timer(occ, s.start, s.goal)[0]
        for k, v in t_a.items():
            totals[k].append(v)
    med = {k: statistics.median(v) for k, v in totals.items()}
    size = "x".join(str(n) for n in occ.shape)
    rows = [Row(NAME, f"Moving AI {name} ({size}), {len(scen)} scenarios: plan() total, compiled kernels",
                med["plan()"], "s", note=f"compile_above=0; largest |length - optimal| {worst:.2e} cells")]
    if small:
        rows.append(Row(NAME, f"Moving AI {name}: plan() total, default form (plain kernels: {occ.size:,} "
                        "cells <= compile_above)", med["default"], "s",
                        note="informational: no numba on a small map"))
    rows += [Row(NAME, f"Moving AI {name}: {a.label} total", med[a.short], "s", note=a.problem) for a in mine]
    rows += [Row(NAME, f"ratio plan() compiled / {a.short} {name}", med["plan()"] / med[a.short], "",
                 a.ratio_target[2], note=a.problem) for a in mine]
    log(f"{name}: " + ", ".join(f"{k} {v:.4f} s" for k, v in med.items()))
    return rows


def run(repeats: int = 5, seed: int = 0, shapes: tuple[tuple[int, ...], ...] | None = None,
        memory: bool = True, arena: bool = True, log: Callable[[str], None] = print) -> list[Row]:
    shapes = SHAPES if shapes is None else shapes
    anchors, rows = available()
    for skipped in rows:
        log(f"{skipped.what}: skipped, {skipped.note}")
    t0 = time.perf_counter()
    plan(np.zeros((4, 4), dtype=bool), (0, 0), (3, 3), compile_above=0)
    plan(np.zeros((3, 3, 3), dtype=bool), (0, 0, 0), (2, 2, 2), compile_above=0)
    rows.append(Row(NAME, "numba warm-up (compile or cache load of search and climb)",
                    time.perf_counter() - t0, "s"))
    pool = BufferPool()
    for shape in shapes:
        occ, start, goal = make_map(shape, seed)
        name = "x".join(str(s) for s in shape)
        rows += bench_map(occ, start, goal, name, anchors, _repeats(shape, repeats), pool, log)
        if shape == (1000, 1000):
            rows += bench_field(occ, start, goal, name, repeats, pool, log)
    pool.clear()
    if arena:
        for name in MOVINGAI:
            rows += bench_movingai(name, anchors, max(1, repeats // 2), log)
    if memory and any(len(s) == 3 for s in shapes):
        occ, start, goal = make_map(next(s for s in shapes if len(s) == 3), seed)
        tracemalloc.start()
        plan(occ, start, goal)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        rows.append(Row(NAME, "3D plan peak memory (tracemalloc, numpy buffers)", peak / 2**20, "MiB"))
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quick", action="store_true", help="only 1000² and 100³, no Moving AI maps")
    args = p.parse_args(argv)
    quick = args.quick
    print(rows_table(run(args.repeats, args.seed, QUICK_SHAPES if quick else SHAPES, arena=not quick)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
