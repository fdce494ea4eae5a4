"""Benchmark: plan() (default method ``field``) against skimage.graph.MCP_Geometric and python-tcod's
tcod.path, same maps, same process.

    python bench/bench_planner.py [--repeats N] [--seed S] [--no-3d]

Maps: 2D 1000 x 1000 and 3D 100 x 100 x 100, 20 % random obstacles (fixed seed; start and goal corners kept
free), corner to corner. Times are medians over the repeats after a warm-up (numba compilation / cache load
is timed separately; the three run interleaved). MCP allows corner cutting, so its length is only reported,
not compared; plan()'s length is checked against a full exact field (``NeuralField.complete()``). tcod
(``tcod.path.Pathfinder``, Dijkstra, integer edge costs 1000 / 1414 / 1732 for straight / diagonal /
3D-diagonal moves: a ``SimpleGraph`` in 2D, a ``CustomGraph`` with a 3 x 3 x 3 edge map in 3D) also cuts
corners and rounds the diagonal costs; its length is the Euclidean length of its path. Peak memory of the 3D
plan is measured with tracemalloc (numpy buffers), without a buffer pool so that the plan allocates all of
its state (in the timed runs a new field reuses the buffers of the previous one through the ``BufferPool``
the benchmark owns, as the planner service's mission core does).

Both yardsticks are optional (``pip install -e '.[bench]'``; ``.[test]`` has scikit-image only): one that
does not import is one ``skipped`` row saying so, and plan() is still timed against the others.
"""

from __future__ import annotations

import argparse
import importlib
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.report import Row, rows_table
from services.planner import NeuralField, plan
from services.planner.field import BufferPool

NAME = "planner"


def make_map(shape: tuple[int, ...], seed: int) -> tuple[np.ndarray, tuple[int, ...], tuple[int, ...]]:
    occ = np.random.default_rng(seed).random(shape) < 0.2
    start, goal = (0,) * len(shape), tuple(s - 1 for s in shape)
    occ[start] = occ[goal] = False
    return occ, start, goal


def path_length(path: np.ndarray) -> float:
    d = np.diff(np.asarray(path, dtype=float), axis=0)
    return float(np.sqrt((d * d).sum(axis=1)).sum())


def time_mcp(occ: np.ndarray, start: tuple[int, ...], goal: tuple[int, ...]) -> tuple[float, float]:
    from skimage.graph import MCP_Geometric

    t0 = time.perf_counter()
    mcp = MCP_Geometric(np.where(occ, np.inf, 1.0), fully_connected=True)
    costs, _ = mcp.find_costs([start], [goal])
    mcp.traceback(goal)
    return time.perf_counter() - t0, float(costs[goal])


def time_tcod(occ: np.ndarray, start: tuple[int, ...], goal: tuple[int, ...]) -> tuple[float, float]:
    import tcod.path

    t0 = time.perf_counter()
    cost = np.where(occ, 0, 1).astype(np.int32)  # 0: blocked
    graph: tcod.path.SimpleGraph | tcod.path.CustomGraph
    if occ.ndim == 2:
        graph = tcod.path.SimpleGraph(cost=cost, cardinal=1000, diagonal=1414)
    else:
        graph = tcod.path.CustomGraph(occ.shape)
        edges = np.zeros((3,) * occ.ndim, dtype=np.int32)
        for idx in np.ndindex(*edges.shape):
            edges[idx] = (0, 1000, 1414, 1732)[sum(abs(i - 1) for i in idx)]
        graph.add_edges(edge_map=edges, cost=cost)
    pf = tcod.path.Pathfinder(graph)
    pf.add_root(start)
    pf.resolve(goal)
    path = pf.path_to(goal)
    dt = time.perf_counter() - t0
    if len(path) == 0 or tuple(path[-1]) != tuple(goal):
        raise AssertionError("tcod found no path")
    return dt, path_length(path)


def median_time(fn: Callable[[], float], repeats: int) -> float:
    return statistics.median(fn() for _ in range(repeats))


SHAPES: tuple[tuple[int, ...], ...] = ((1000, 1000), (100, 100, 100))


@dataclass(frozen=True, slots=True)
class Anchor:
    """A yardstick: its short name (in the ratio rows), what it is, the module it needs, the
    distribution that installs it, its timer and how its path length is to be read."""

    short: str
    label: str
    module: str
    dist: str
    timer: Callable[[np.ndarray, tuple[int, ...], tuple[int, ...]], tuple[float, float]]
    length_note: str
    ratio_target: str


ANCHORS = (
    Anchor("MCP", "skimage MCP_Geometric", "skimage.graph", "scikit-image", time_mcp, "cuts corners",
           "<= 1.0 (aim <= 0.25)"),
    Anchor("tcod", "tcod.path Pathfinder", "tcod.path", "tcod", time_tcod, "cuts corners, integer costs",
           "<= 1.0"),
)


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


def run(repeats: int = 5, seed: int = 0, shapes: tuple[tuple[int, ...], ...] | None = None,
        memory: bool = True, log: Callable[[str], None] = print) -> list[Row]:
    shapes = SHAPES if shapes is None else shapes
    anchors, rows = available()
    for skipped in rows:
        log(f"{skipped.what}: skipped, {skipped.note}")
    t0 = time.perf_counter()
    plan(np.zeros((4, 4), dtype=bool), (0, 0), (3, 3))
    plan(np.zeros((3, 3, 3), dtype=bool), (0, 0, 0), (2, 2, 2))
    rows.append(Row(NAME, "numba warm-up (compile or cache load)", time.perf_counter() - t0, "s"))
    pool = BufferPool()
    for shape in shapes:
        occ, start, goal = make_map(shape, seed)
        name = "x".join(str(s) for s in shape)
        r = plan(occ, start, goal, pool=pool)
        for a in anchors:
            a.timer(occ, start, goal)
        tp: list[float] = []
        ta: dict[str, list[float]] = {a.short: [] for a in anchors}
        lengths: dict[str, float] = {}
        for _ in range(repeats):  # interleaved, so that load from other processes hits all alike
            t = time.perf_counter()
            r = plan(occ, start, goal, pool=pool)
            tp.append(time.perf_counter() - t)
            for a in anchors:
                dt, lengths[a.short] = a.timer(occ, start, goal)
                ta[a.short].append(dt)
        f = NeuralField(occ, goal)
        f.complete()
        exact = f.distance(start)
        assert abs(r.length - exact) <= 1e-9 * exact, (r.length, exact)
        mp = statistics.median(tp)
        med = {k: statistics.median(v) for k, v in ta.items()}
        rows.append(Row(NAME, f"plan() {name}, 20 % obstacles, corner to corner", mp, "s"))
        rows += [Row(NAME, f"{a.label} {name}", med[a.short], "s") for a in anchors]
        rows += [Row(NAME, f"ratio plan() / {a.short} {name}", mp / med[a.short], "", a.ratio_target)
                 for a in anchors]
        rows.append(Row(NAME, f"path length {name}: plan() (exact, no corner cutting)", r.length, "cells"))
        rows += [Row(NAME, f"path length {name}: {a.short} ({a.length_note})", lengths[a.short], "cells")
                 for a in anchors]
        log(f"{name}: plan() {mp:.4f} s, " + ", ".join(f"{k} {v:.4f} s" for k, v in med.items())
            + f"; lengths {r.length:.3f} / " + " / ".join(f"{v:.3f}" for v in lengths.values())
            + f" (exact {exact:.3f})")
        del f
    if memory and any(len(s) == 3 for s in shapes):
        occ, start, goal = make_map(next(s for s in shapes if len(s) == 3), seed)
        pool.clear()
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
    p.add_argument("--no-3d", action="store_true", help="only the 2D map")
    args = p.parse_args(argv)
    shapes = ((1000, 1000),) if args.no_3d else ((1000, 1000), (100, 100, 100))
    print(rows_table(run(args.repeats, args.seed, shapes)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
