"""Benchmark: the vehicle's size (docs/planner.md, "The vehicle's size").

    python bench/bench_vehicle_size.py [--quick] [--no-flight]

1. The cost of the configuration space: a full inflation (``services.planner.inflate``) of a 1000^2
   map (20 % random obstacles) and a 100^3 one for hull radii of 1.6, 4 and 10 cells, and the
   incremental re-inflation of map updates (one cell added / removed, a MapUpdate of
   ``MAP_UPDATE_CHUNK`` scattered cells, a 30 x 30 block) beside a full re-inflation.
2. The demo scenario (scenarios/demo.toml, 1 m cells): plan length and the least hull clearance of the
   plan (radius 0.29 m, a BlueROV2's circumscribed radius) without and with inflation.
3. Demo flights on the emulator with the hull rule on (``[vehicle] radius = 0.29``): the least true
   clearance of the hull over the flight, collisions and arrival, without and with inflation.

Times are medians over repeats on a shared machine: reported, not asserted.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocol.messages import MAP_UPDATE_CHUNK, Goal, NavState, Plan
from protocol.scenario import load_scenario
from services.planner.inflate import Inflation, inflate
from services.planner.mission import MissionPlanner, PlannerSettings
from sim.physics import ObstacleMap

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "scenarios" / "demo.toml"
RADIUS = 0.29  # [m] BlueROV2: 0.46 x 0.34 m, half its diagonal


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(out)


def inflation_costs(repeats: int) -> None:
    rng = np.random.default_rng(1)
    print("inflation cost (median ms)")
    for shape in ((1000, 1000), (100, 100, 100)):
        occ = rng.random(shape) < 0.2
        for r in (1.6, 4.0, 10.0):
            if len(shape) == 3 and r > 4.0:
                continue
            full = median_ms(lambda occ=occ, r=r: inflate(occ, r), repeats)
            inf = Inflation(occ, r)
            free = tuple(int(x) for x in np.argwhere(~occ)[0])
            scattered = {tuple(int(x) for x in rng.integers(0, shape)): True for _ in range(MAP_UPDATE_CHUNK)}
            block = {c: True for c in np.ndindex(*((30,) * len(shape)))} if len(shape) == 2 else \
                {c: True for c in np.ndindex(10, 10, 10)}

            def one(inf=inf, free=free) -> None:
                inf.update({free: True})
                inf.update({free: False})

            def many(inf=inf, changes=scattered) -> None:
                inf.update(changes)
                inf.update({c: False for c in changes})

            def box(inf=inf, changes=block) -> None:
                inf.update(changes)
                inf.update({c: False for c in changes})

            print(f"  {'x'.join(map(str, shape))}, r {r:g} cells: full {full:.1f} ms; update: one cell "
                  f"{median_ms(one, repeats) / 2:.3f} ms, {MAP_UPDATE_CHUNK} scattered cells "
                  f"{median_ms(many, repeats) / 2:.1f} ms, a {len(block)}-cell block "
                  f"{median_ms(box, repeats) / 2:.2f} ms")


def demo_plans() -> None:
    sc = load_scenario(DEMO)
    occ = sc.occupancy()
    hull = ObstacleMap(occ, sc.cell_size, sc.origin, radius=RADIUS)
    print(f"demo plans ({DEMO.name}, {sc.cell_size:g} m cells), hull radius {RADIUS} m")
    for radius, clearance, smooth in ((0.0, 0.0, False), (RADIUS, 0.0, False), (RADIUS, 0.1, False),
                                      (RADIUS, 0.3, False), (0.0, 0.0, True), (RADIUS, 0.3, True)):
        mp = MissionPlanner(occ, PlannerSettings(cell_size=sc.cell_size, origin=sc.origin, smooth=smooth,
                                                 radius=radius, clearance=clearance))
        mp.handle_nav(NavState(stamp=0.0, position=(*sc.start, 0.0), velocity=(0.0, 0.0, 0.0)), 0.0)
        assert sc.goal is not None
        plan = next(o for o in mp.handle_goal(Goal(stamp=0.0, position=sc.goal, id="d"), 0.0)
                    if isinstance(o, Plan))
        print(f"  radius {radius:g} + clearance {clearance:g} m{' (smoothed)' if smooth else ''}: "
              f"length {plan.length:.3f} m, least hull clearance of the plan "
              f"{plan_clearance(hull, plan):+.3f} m, "
              f"{int(mp.occ.sum() - mp.cspace.raw.sum())} cells inflated")


def plan_clearance(grid: ObstacleMap, plan: Plan) -> float:
    wps = np.asarray(plan.waypoints)
    return min(grid.clearance(a + t * (b - a)) for a, b in zip(wps, wps[1:], strict=False)
               for t in np.linspace(0.0, 1.0, 50))


def demo_flights(clearances: tuple[float, ...]) -> None:
    from bench.support.harness import running, wait_for
    from bench.support.missions import converged_current, fly

    sc = load_scenario(DEMO)
    hull = ObstacleMap(sc.occupancy(), sc.cell_size, sc.origin, radius=RADIUS)
    print(f"demo flights on the emulator, hull rule on (radius {RADIUS} m)")
    for radius, clearance in ((0.0, 0.0), *((RADIUS, c) for c in clearances)):  # the planner's
        with tempfile.TemporaryDirectory() as d:
            tmp = Path(d)
            text = DEMO.read_text().replace('"../maps/demo.npy"', f'"{ROOT / "maps" / "demo.npy"}"')
            path = tmp / "demo_hull.toml"  # the simulator's hull: RADIUS
            path.write_text(text.replace("[vehicle]\n", f"[vehicle]\nradius = {RADIUS}\n"))
            extra = {"planner": ["--radius", str(radius), "--clearance", str(clearance)]}
            with running(tmp, path, extra=extra) as st:
                wait_for(lambda st=st: converged_current(st), 30, "the current estimate")
                assert sc.goal is not None
                outcome, plan, track, collided = fly(st, "demo", goal=list(sc.goal), timeout=60,
                                                     must_end=False)
                truth = st.rec.snapshot("truth")
                least = min(hull.clearance(p[:2]) for p in track)
                n = truth[-1].collisions if truth else -1
                print(f"  planner radius {radius:g} + clearance {clearance:g} m: {outcome}, plan "
                      f"{plan.length:.2f} m, least true hull clearance {least:+.3f} m, collisions {n}"
                      f"{' (in contact at the end)' if collided else ''}", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python bench/bench_vehicle_size.py")
    ap.add_argument("--quick", action="store_true", help="fewer repeats, one flight pair")
    ap.add_argument("--no-flight", action="store_true", help="no closed-loop flights")
    ns = ap.parse_args(argv)
    inflation_costs(3 if ns.quick else 7)
    demo_plans()
    if not ns.no_flight:
        demo_flights((0.3,) if ns.quick else (0.1, 0.3))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
