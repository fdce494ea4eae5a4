"""1 m/s step response of the project's simulated vehicle under both velocity semantics.

    .venv/bin/python bench/bench_semantics_step.py [--duration S]

The simulator's World (sim/ardusub.py, the physics the ``python -m sim`` process runs, stepped at
its 50 Hz loop) from rest, engaged at t = 0 with a 1 m/s north velocity setpoint: ``water_relative``
(the paper's first-order vehicle, tau 0.5 s) and ``over_ground`` (ArduSub GUIDED on the vectored
SITL body), in still water and in 0.5 m/s currents along and across the setpoint. Prints the times
to 63 / 90 / 95 % of the step over ground, the over-ground velocity at 5, 10 and 20 s and the
largest cross velocity [m/s].
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocol.scenario import parse_scenario
from sim.service import build_world


def response(semantics: str, speed: float, direction: float, duration: float) -> np.ndarray:
    sc = parse_scenario({"map": {"size": [400, 400]},
                         "vehicle": {"start": [200.0, 200.0], "velocity_semantics": semantics},
                         "current": {"speed": speed, "direction_deg": direction}})
    world, _ = build_world(sc)
    out = []
    for _ in range(int(duration * 50)):
        world.advance(0.02, np.array([1.0, 0.0]), True)
        out.append((world.state.t, *world.ground_velocity))
    return np.array(out)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=60.0)
    ns = p.parse_args()
    print(f"{'semantics':>15} {'current':>12} | {'t63':>6} {'t90':>6} {'t95':>6} | "
          f"{'v@5s':>6} {'v@10s':>6} {'v@20s':>6} | {'max cross':>9}")
    for sem in ("water_relative", "over_ground"):
        for speed, d in ((0.0, 0.0), (0.5, 0.0), (0.5, 180.0), (0.5, 90.0)):
            r = response(sem, speed, d, ns.duration)
            # over ground the water_relative vehicle settles on 1 m/s + the current
            final = 1.0 + (speed * np.cos(np.radians(d)) if sem == "water_relative" else 0.0)

            def first(frac: float, r=r, final=final) -> str:
                hit = np.nonzero(r[:, 1] >= frac * final)[0]
                return f"{r[hit[0], 0]:6.2f}" if hit.size else f"{'>' + format(ns.duration, 'g'):>6}"

            at = [r[min(len(r) - 1, int(t * 50) - 1), 1] for t in (5, 10, 20)]
            cross = float(np.max(np.abs(r[:, 2] - (speed * np.sin(np.radians(d)) if sem == "water_relative"
                                                   else 0.0))))
            cur = f"{speed:g}@{d:g}deg" if speed else "none"
            print(f"{sem:>15} {cur:>12} | {first(0.632)} {first(0.9)} {first(0.95)} | "
                  f"{at[0]:6.3f} {at[1]:6.3f} {at[2]:6.3f} | {cross:9.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
