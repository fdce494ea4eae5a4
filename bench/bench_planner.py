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
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable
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


def run(repeats: int = 5, seed: int = 0, shapes: tuple[tuple[int, ...], ...] = SHAPES,
        memory: bool = True, log: Callable[[str], None] = print) -> list[Row]:
    rows: list[Row] = []
    t0 = time.perf_counter()
    plan(np.zeros((4, 4), dtype=bool), (0, 0), (3, 3))
    plan(np.zeros((3, 3, 3), dtype=bool), (0, 0, 0), (2, 2, 2))
    rows.append(Row(NAME, "numba warm-up (compile or cache load)", time.perf_counter() - t0, "s"))
    pool = BufferPool()
    for shape in shapes:
        occ, start, goal = make_map(shape, seed)
        name = "x".join(str(s) for s in shape)
        r = plan(occ, start, goal, pool=pool)
        time_mcp(occ, start, goal)
        time_tcod(occ, start, goal)
        tp, tm, tt = [], [], []
        for _ in range(repeats):  # interleaved, so that load from other processes hits all three alike
            t = time.perf_counter()
            r = plan(occ, start, goal, pool=pool)
            tp.append(time.perf_counter() - t)
            dt, mcp_len = time_mcp(occ, start, goal)
            tm.append(dt)
            dt, tcod_len = time_tcod(occ, start, goal)
            tt.append(dt)
        f = NeuralField(occ, goal)
        f.complete()
        exact = f.distance(start)
        assert abs(r.length - exact) <= 1e-9 * exact, (r.length, exact)
        mp, mm, mt = statistics.median(tp), statistics.median(tm), statistics.median(tt)
        ratio_target = "<= 1.0 (aim <= 0.25)"
        rows += [
            Row(NAME, f"plan() {name}, 20 % obstacles, corner to corner", mp, "s"),
            Row(NAME, f"skimage MCP_Geometric {name}", mm, "s"),
            Row(NAME, f"tcod.path Pathfinder {name}", mt, "s"),
            Row(NAME, f"ratio plan() / MCP {name}", mp / mm, "", ratio_target),
            Row(NAME, f"ratio plan() / tcod {name}", mp / mt, "", "<= 1.0"),
            Row(NAME, f"path length {name}: plan() (exact, no corner cutting)", r.length, "cells"),
            Row(NAME, f"path length {name}: MCP (cuts corners)", mcp_len, "cells"),
            Row(NAME, f"path length {name}: tcod (cuts corners, integer costs)", tcod_len, "cells"),
        ]
        log(f"{name}: plan() {mp:.4f} s, MCP {mm:.4f} s, tcod {mt:.4f} s; lengths {r.length:.3f} / "
            f"{mcp_len:.3f} / {tcod_len:.3f} (exact {exact:.3f})")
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
