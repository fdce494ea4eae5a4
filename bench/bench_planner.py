"""Benchmark: plan() (default method ``field``) against skimage.graph.MCP_Geometric, same maps, same process.

    python bench/bench_planner.py [--repeats N] [--seed S]

Maps: 2D 1000 x 1000 and 3D 100 x 100 x 100, 20 % random obstacles (fixed seed; start and goal corners kept
free), corner to corner.  Times are medians over the repeats after a warm-up (numba compilation / cache load
is timed separately).  MCP allows corner cutting, so its length is only reported, not compared; plan()'s
length is checked against a full exact field (``NeuralField.complete()``).  Peak memory of the 3D plan is
measured with tracemalloc (numpy buffers) and as the RSS growth, without a buffer pool so that the plan
allocates all of its state (in the timed runs a new field reuses the buffers of the previous one through the
``BufferPool`` the benchmark owns, as the planner service's mission core does).
"""

from __future__ import annotations

import argparse
import resource
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from services.planner import NeuralField, plan
from services.planner.field import BufferPool


def make_map(shape: tuple[int, ...], seed: int) -> tuple[np.ndarray, tuple[int, ...], tuple[int, ...]]:
    occ = np.random.default_rng(seed).random(shape) < 0.2
    start, goal = (0,) * len(shape), tuple(s - 1 for s in shape)
    occ[start] = occ[goal] = False
    return occ, start, goal


def time_mcp(occ: np.ndarray, start: tuple[int, ...], goal: tuple[int, ...]) -> tuple[float, float]:
    from skimage.graph import MCP_Geometric

    t0 = time.perf_counter()
    mcp = MCP_Geometric(np.where(occ, np.inf, 1.0), fully_connected=True)
    costs, _ = mcp.find_costs([start], [goal])
    mcp.traceback(goal)
    return time.perf_counter() - t0, float(costs[goal])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)

    t0 = time.perf_counter()
    plan(np.zeros((4, 4), dtype=bool), (0, 0), (3, 3))
    plan(np.zeros((3, 3, 3), dtype=bool), (0, 0, 0), (2, 2, 2))
    warm = time.perf_counter() - t0
    print(f"numba warm-up (compile or cache load): {warm:.2f} s")
    print(
        f"{'map':>14} {'plan() [s]':>11} {'MCP [s]':>9} {'ratio':>7} {'plan length':>12} {'exact':>12} "
        f"{'MCP length':>11}"
    )
    pool = BufferPool()
    for shape in [(1000, 1000), (100, 100, 100)]:
        occ, start, goal = make_map(shape, args.seed)
        plan(occ, start, goal, pool=pool)
        time_mcp(occ, start, goal)
        tp, tm = [], []
        for _ in range(args.repeats):
            t = time.perf_counter()
            r = plan(occ, start, goal, pool=pool)
            tp.append(time.perf_counter() - t)
            dt, mcp_len = time_mcp(occ, start, goal)
            tm.append(dt)
        f = NeuralField(occ, goal)
        f.complete()
        exact = f.distance(start)
        assert abs(r.length - exact) <= 1e-9 * exact, (r.length, exact)
        mp, mm = statistics.median(tp), statistics.median(tm)
        name = "x".join(str(s) for s in shape)
        print(
            f"{name:>14} {mp:11.4f} {mm:9.4f} {mp / mm:7.3f} {r.length:12.4f} {exact:12.4f} {mcp_len:11.4f}"
        )
    occ, start, goal = make_map((100, 100, 100), args.seed)
    del f
    pool.clear()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    plan(occ, start, goal)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(
        f"3D plan peak memory: tracemalloc {peak / 2**20:.1f} MiB, "
        f"max-RSS growth {(rss1 - rss0) / 1024:.1f} MiB "
        f"(process max RSS {rss1 / 1024:.0f} MiB)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
