"""The same missions on both vehicles: the project's simulator and the ArduSub SITL firmware.

    python bench/bench_vehicles.py [--ardusub PATH] [--cases 0:0,0.3:90,0.5:135] [--vehicles sim,ardusub]
                                   [--sim-semantics water_relative|over_ground]

The 2D map of tests/sitl/test_closed_loop.py (14 x 12 m, a block in the middle, (2, 2) -> (11, 9)
at 1 m/s), in still water and in uniform currents (speed [m/s] : direction it flows towards
[deg]). For each vehicle one stack (bench/flights.py); for each case:

- sim (``python -m sim``, ``velocity_semantics`` pinned by ``--sim-semantics``, default water_relative,
  the controller sending v_plan; over_ground: the controller ``--velocity-semantics over_ground``): a
  fresh simulator at the start in that current and a fresh estimator; the goal is sent once the current
  estimate has converged (0.05 m/s);
- ardusub (``--ardusub`` or ``$ARDUSUB_SITL``; the controller ``--velocity-semantics over_ground``): one
  SITL for all cases, engaged at the start, the current set by PARAM_SET of SIM_WIND_SPD/DIR; the vehicle
  flies back to the start (not measured), holds there for 5 s in the new current, then flies the measured
  mission.

Printed side by side: arrival time (goal sent -> goal_reached), travelled length of the true
track, the largest distance of the true track from the plan in force, collisions, and the
mean error of the current estimate against the true current during the flight.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.flights import Measured, current_label, vehicle_run
from bench.report import format_table
from sitl import ArdusubError
from sitl.setup import resolve_binary


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--ardusub", type=Path, default=None, help="ArduSub SITL binary (default $ARDUSUB_SITL)")
    ap.add_argument("--cases", default="0:0,0.3:90,0.5:135", help="speed:direction_to,...")
    ap.add_argument("--vehicles", default="sim,ardusub")
    ap.add_argument("--sim-semantics", choices=("water_relative", "over_ground"), default="water_relative")
    ns = ap.parse_args()
    cases = [(float(a), float(b)) for a, b in (c.split(":") for c in ns.cases.split(","))]
    vehicles = ns.vehicles.split(",")
    tmp = Path(tempfile.mkdtemp(prefix="bench-vehicles-"))
    results: dict[str, list[Measured]] = {}
    if "sim" in vehicles:
        sim = f"sim/{ns.sim_semantics}"
        ctl = "v_plan" if ns.sim_semantics == "water_relative" else "over_ground"
        with vehicle_run(tmp / "sim", "sim") as vr:
            results["sim"] = [vr.flight(sim, ctl, s, d, timeout=60) for s, d in cases]
    if "ardusub" in vehicles:
        try:
            binary = resolve_binary(ns.ardusub)
        except ArdusubError as exc:
            print(f"bench_vehicles: {exc}", file=sys.stderr)
            return 2
        with vehicle_run(tmp / "ardusub", "ardusub", ardusub=binary) as vr:
            results["ardusub"] = [vr.flight("ardusub", "over_ground", s, d, timeout=60) for s, d in cases]
    print(f"\n{len(cases)} missions per vehicle, 14 x 12 m map with a block, (2, 2) -> (11, 9) m at 1 m/s; "
          f"{os.cpu_count()} CPU(s)")
    head = ("current", "vehicle", "arrival [s]", "travelled [m]", "planned [m]", "max xtrack [m]",
            "|est-true| [m/s]", "collision")
    body = []
    for i, (speed, d) in enumerate(cases):
        for v, flights in results.items():
            f = flights[i].flight
            arrival = f"{f.time_s:.1f}" if f.outcome == "reached" else f"{f.outcome} ({f.time_s:.0f})"
            body.append((current_label(speed, d), v, arrival, f"{f.travelled_m:.2f}", f"{f.planned_m:.2f}",
                         f"{f.max_xtrack_m:.3f}", f"{f.current_error:.3f}", "yes" if f.collided else "no"))
    print(format_table(head, body, markdown=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
