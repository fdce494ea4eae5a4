"""Benchmark of path tracking in the current: CBNNP (compensated) against BNNP (v_d as is).

    python bench/bench_tracking.py [--directions 0,90,135,180,270] [--speed 0.5]
                                   [--semantics water_relative|over_ground] [--no-bnnp]

Runs the SITL stack (router, services, simulator as processes on loopback) on the 2D map of
tests/sitl/test_closed_loop.py: 14 x 12 m with a block, (2, 2) -> (11, 9) at 1 m/s. For every
current direction the simulator (a fresh vehicle at the start) and the estimator restart, the
goal is sent once the current estimate has settled, and the largest distance of the true track
from the plan and the flight time (goal sent to goal_reached) are printed, with compensation and
then with ``--no-compensation``.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from services.controller.guidance import max_cross_track
from tests.support.harness import Stack, track_length, wait_for
from tests.support.missions import GOAL, converged_current, fly, restart_sim, write_scenario


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--directions", default="0,90,135,180,270")
    ap.add_argument("--speed", type=float, default=0.5, help="current speed [m/s]")
    ap.add_argument("--semantics", choices=("water_relative", "over_ground"), default=None,
                    help="the simulated vehicle's [vehicle] velocity_semantics "
                         "(default: the scenario default)")
    ap.add_argument("--no-bnnp", action="store_true", help="only the compensated runs")
    ns = ap.parse_args()
    sem = {} if ns.semantics is None else {"velocity_semantics": ns.semantics}
    dirs = [float(d) for d in ns.directions.split(",")]
    tmp = Path(tempfile.mkdtemp(prefix="bench-tracking-"))
    st = Stack(tmp, write_scenario(tmp, "base", current_speed=ns.speed, **sem))
    try:
        st.start_all()
        st.connect()
        st.wait_alive()
        st.wait_nav()
        for comp in (True,) if ns.no_bnnp else (True, False):
            if not comp:
                st.stop("controller")
                st.extra["controller"] = ["--no-compensation"]
                st.start("controller")
                st.wait_alive()
            for d in dirs:
                restart_sim(st, write_scenario(tmp, f"d{d:g}{comp}", direction_deg=d, current_speed=ns.speed,
                                               **sem))
                try:
                    wait_for(lambda: converged_current(st), 30, "the current estimate to settle")
                except AssertionError:  # e.g. an over-ground vehicle holding station hides the current
                    cur, tru = st.rec.snapshot("current")[-1], st.rec.snapshot("truth")[-1]
                    print(f"  the estimate {[round(x, 3) for x in cur.velocity]} did not settle on the "
                          f"true {[round(x, 3) for x in tru.current]} in 30 s; flying anyway", flush=True)
                t_sent = time.monotonic()
                out, plan, track, collided = fly(st, f"{'cbnnp' if comp else 'bnnp'}-{d:g}", timeout=45,
                                                 must_end=False)
                flight = time.monotonic() - t_sent
                xt = max_cross_track([p[:2] for p in track], plan.waypoints)
                print(f"{'CBNNP' if comp else 'BNNP '} current {ns.speed:g} m/s at {d:5.1f} deg: "
                      f"max cross-track {xt:.3f} m, "
                      f"{f'arrived in {flight:.1f} s' if out == 'reached' else 'did not arrive'}, "
                      f"travelled {track_length(track):.2f} m of {plan.length:.2f} m planned, "
                      f"{'collision' if collided else 'no collision'}, "
                      f"ends {math.dist(track[-1][:2], GOAL):.2f} m from the goal", flush=True)
    finally:
        st.close()
        st.stop_all()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
