"""1 m/s step response of the project's simulated vehicle under both velocity semantics.

    .venv/bin/python bench/bench_semantics_step.py [--duration S]

The simulator's World (sim/world.py, the physics the ``python -m sim`` process runs, stepped at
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

from bench.report import Row
from protocol.scenario import parse_scenario
from sim.service import build_world

NAME = "step"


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


CASES = ((0.0, 0.0), (0.5, 0.0), (0.5, 180.0), (0.5, 90.0))


def metrics(semantics: str, speed: float, direction: float, duration: float) -> dict[str, float]:
    """Times to 63 / 90 / 95 % of the step over ground [s] (nan: not within ``duration``), the
    over-ground velocity at 5, 10 and 20 s and the largest cross velocity [m/s]."""
    r = response(semantics, speed, direction, duration)
    # over ground the water_relative vehicle settles on 1 m/s + the current
    wr = semantics == "water_relative"
    final = 1.0 + (speed * np.cos(np.radians(direction)) if wr else 0.0)
    out: dict[str, float] = {}
    for frac in (0.632, 0.9, 0.95):
        hit = np.nonzero(r[:, 1] >= frac * final)[0]
        out[f"t{round(frac * 100)}"] = float(r[hit[0], 0]) if hit.size else float("nan")
    for t in (5, 10, 20):
        out[f"v{t}"] = float(r[min(len(r) - 1, int(t * 50) - 1), 1])
    out["cross"] = float(np.max(np.abs(r[:, 2] - (speed * np.sin(np.radians(direction)) if wr else 0.0))))
    return out


def rows(duration: float = 60.0) -> list[Row]:
    """The step response in still water and the cross velocity in a 0.5 m/s cross current, per semantics."""
    out = []
    for sem in ("water_relative", "over_ground"):
        m = metrics(sem, 0.0, 0.0, duration)
        x = metrics(sem, 0.5, 90.0, duration)
        out += [Row(NAME, f"simulator {sem}: 1 m/s step, time to 63 % / 90 %",
                    f"{m['t63']:.2f} s / {m['t90']:.2f} s"),
                Row(NAME, f"simulator {sem}: velocity 5 s / 20 s into the step",
                    f"{m['v5']:.2f} / {m['v20']:.2f} m/s"),
                Row(NAME, f"simulator {sem}: largest cross velocity in a 0.5 m/s cross current", x["cross"],
                    "m/s")]
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--duration", type=float, default=60.0)
    ns = p.parse_args()
    print(f"{'semantics':>15} {'current':>12} | {'t63':>6} {'t90':>6} {'t95':>6} | "
          f"{'v@5s':>6} {'v@10s':>6} {'v@20s':>6} | {'max cross':>9}")
    for sem in ("water_relative", "over_ground"):
        for speed, d in CASES:
            m = metrics(sem, speed, d, ns.duration)
            ts = " ".join(f"{m[k]:6.2f}" if m[k] == m[k] else f"{'>' + format(ns.duration, 'g'):>6}"
                          for k in ("t63", "t90", "t95"))
            cur = f"{speed:g}@{d:g}deg" if speed else "none"
            print(f"{sem:>15} {cur:>12} | {ts} | {m['v5']:6.3f} {m['v10']:6.3f} {m['v20']:6.3f} | "
                  f"{m['cross']:9.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
