"""The same missions on both vehicles: the project's simulator and the ArduSub SITL firmware.

    python bench/bench_vehicles.py [--ardusub PATH] [--cases 0:0,0.3:90,0.5:135] [--vehicles sim,ardusub]

The 2D map of tests/sitl/test_closed_loop.py (14 x 12 m, a block in the middle, (2, 2) -> (11, 9)
at 1 m/s), in still water and in uniform currents (speed [m/s] : direction it flows towards
[deg]). For each vehicle one stack; for each case:

- sim (``python -m sim``): a fresh simulator at the start in that current and a fresh estimator;
  the goal is sent once the current estimate has converged (0.05 m/s);
- ardusub (``--ardusub`` or ``$ARDUSUB_SITL``): one SITL for all cases, engaged at the start,
  the current set by PARAM_SET of SIM_WIND_SPD/DIR; the vehicle flies back to the start (not
  measured), holds there for 5 s in the new current, then flies the measured mission.

Printed side by side: arrival time (goal sent -> goal_reached), travelled length of the true
track, the largest distance of the true track from the plan in force, collisions, and the
mean error of the current estimate against the true current during the flight.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from deploy import ardusub as asub
from tests.support.harness import Stack, engage_at_start, set_current, to_local, wait_for
from tests.support.missions import GOAL, START, converged_current, restart_sim, write_scenario
from tests.support.vehicle_missions import Flight, fly_measured


def bench_sim(tmp: Path, cases: list[tuple[float, float]]) -> list[Flight]:
    out = []
    tmp.mkdir(parents=True, exist_ok=True)
    st = Stack(tmp, write_scenario(tmp, "sim-base", current_speed=0.0))
    try:
        st.start_all()
        st.connect()
        st.wait_alive()
        st.wait_nav()
        for speed, d in cases:
            restart_sim(st, write_scenario(tmp, f"sim-{speed:g}-{d:g}", current_speed=speed, direction_deg=d))
            wait_for(lambda: converged_current(st), 30, "the current estimate to settle")
            out.append(fly_measured(st, f"sim-{speed:g}-{d:g}", list(GOAL), timeout=60))
            print(f"sim     {speed:g} m/s -> {d:g} deg: {out[-1]}", flush=True)
    finally:
        st.close()
        st.stop_all()
    return out


def bench_ardusub(tmp: Path, cases: list[tuple[float, float]], binary: Path) -> list[Flight]:
    out = []
    tmp.mkdir(parents=True, exist_ok=True)
    st = Stack(tmp, write_scenario(tmp, "ardusub-base", current_speed=0.0), sitl="ardusub", ardusub=binary)
    try:
        st.start_all()
        st.connect()
        st.wait_alive(timeout=60)
        engage_at_start(st)
        for speed, d in cases:
            set_current(st, speed, d)
            here = st.rec.snapshot("truth")[-1].position[:2]
            if math.dist(here, to_local(st, START)) > 0.5:
                fly_measured(st, f"back-{speed:g}-{d:g}", to_local(st, START), timeout=60)
            t_hold = time.monotonic() + 5.0
            wait_for(lambda t=t_hold: time.monotonic() > t, 10, "5 s holding in the current")
            out.append(fly_measured(st, f"ardusub-{speed:g}-{d:g}", to_local(st, GOAL), timeout=60))
            print(f"ardusub {speed:g} m/s -> {d:g} deg: {out[-1]}", flush=True)
    finally:
        st.close()
        st.stop_all()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ardusub", type=Path, default=None, help="ArduSub SITL binary (default $ARDUSUB_SITL)")
    ap.add_argument("--cases", default="0:0,0.3:90,0.5:135", help="speed:direction_to,...")
    ap.add_argument("--vehicles", default="sim,ardusub")
    ns = ap.parse_args()
    cases = [(float(a), float(b)) for a, b in (c.split(":") for c in ns.cases.split(","))]
    vehicles = ns.vehicles.split(",")
    tmp = Path(tempfile.mkdtemp(prefix="bench-vehicles-"))
    results: dict[str, list[Flight]] = {}
    if "sim" in vehicles:
        results["sim"] = bench_sim(tmp / "sim", cases)
    if "ardusub" in vehicles:
        try:
            binary = asub.resolve_binary(ns.ardusub)
        except asub.ArdusubError as exc:
            print(f"bench_vehicles: {exc}", file=sys.stderr)
            return 2
        results["ardusub"] = bench_ardusub(tmp / "ardusub", cases, binary)
    cpu = os.cpu_count()
    print(f"\n{len(cases)} missions per vehicle, 14 x 12 m map with a block, (2, 2) -> (11, 9) m at 1 m/s; "
          f"{cpu} CPU(s)")
    head = ("current", "vehicle", "arrival [s]", "travelled [m]", "planned [m]", "max xtrack [m]",
            "|est-true| [m/s]", "collision")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for i, (speed, d) in enumerate(cases):
        for v, flights in results.items():
            f = flights[i]
            arrival = f"{f.time_s:.1f}" if f.outcome == "reached" else f"{f.outcome} ({f.time_s:.0f})"
            print(f"| {speed:g} m/s -> {d:g} deg | {v} | {arrival} | {f.travelled_m:.2f} | "
                  f"{f.planned_m:.2f} | {f.max_xtrack_m:.3f} | {f.current_error:.3f} | "
                  f"{'yes' if f.collided else 'no'} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
