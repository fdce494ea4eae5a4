"""Benchmark of path tracking in the current: CBNNP (compensated) against BNNP (v_d as is).

    python bench/bench_tracking.py [--directions 0,90,135,180,270] [--speed 0.5]
                                   [--semantics water_relative|over_ground] [--controllers v_plan,v_d]

Runs the SITL stack (router, services, simulator as processes on loopback) on the 2D map of
tests/sitl/test_closed_loop.py: 14 x 12 m with a block, (2, 2) -> (11, 9) at 1 m/s (bench/flights.py).
For every current direction the simulator (a fresh vehicle at the start, its ``velocity_semantics``
pinned by ``--semantics``, default water_relative) and the estimator restart, the goal is sent once the
current estimate has settled, and the largest distance of the true track from the plan is printed, for
each of ``--controllers`` (bench/flights.py CONTROLLERS: ``v_plan`` compensated, ``v_d``
``--no-compensation``, ``over_ground``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.flights import CONTROLLERS, vehicle_run
from bench.matrix import table


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--directions", default="0,90,135,180,270")
    ap.add_argument("--speed", type=float, default=0.5, help="current speed [m/s]")
    ap.add_argument("--semantics", choices=("water_relative", "over_ground"), default="water_relative",
                    help="the simulated vehicle's [vehicle] velocity_semantics (default %(default)s)")
    ap.add_argument("--controllers", default="v_plan,v_d", help=f"among {', '.join(CONTROLLERS)}")
    ap.add_argument("--timeout", type=float, default=45.0, help="flight bound [s]")
    ns = ap.parse_args()
    dirs = [float(d) for d in ns.directions.split(",")]
    ctls = ns.controllers.split(",")
    if any(c not in CONTROLLERS for c in ctls):
        ap.error(f"--controllers: among {', '.join(CONTROLLERS)}")
    tmp = Path(tempfile.mkdtemp(prefix="bench-tracking-"))
    with vehicle_run(tmp, "sim") as vr:
        out = [vr.flight(f"sim/{ns.semantics}", c, ns.speed, d, timeout=ns.timeout)
               for c in ctls for d in dirs]
    print(table(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
