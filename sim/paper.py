"""Reproduction of Zhu & Yang's idealised experiment, Tables I-IV (``python -m sim.paper``).

The vehicle advances one planning step at a time.  At each step the paper planner (method ``paper``,
eqs. (1)-(3), from the cell nearest the vehicle's actual position, with the covered set) picks the next cell;
the desired velocity is ``v_d = |v_d| unit(next - pos)`` with ``|v_d| = 1 m/s`` and the step lasts
``dt = |next - pos| / |v_d|`` [s].  Once in the goal cell the vehicle keeps stepping towards the goal's centre
(same rule) until it is within ``ARRIVAL_TOL`` of it, so that every travelled length ends at the goal.
Over ground the vehicle moves with ``v_cmd + v_cur``:

* BNNP commands ``v_cmd = v_d`` (the current is ignored),
* CBNNP commands ``v_cmd = v_plan = v_d - v_cur`` (eqs. (4)-(5)), so it moves with exactly ``v_d``.

Travelled length = sum of the actual displacements [m] (cell size 1 m).  A cell of a table prints the length
(4 decimals), ``C`` if a travelled segment touched an obstacle cell (closed unit square / cube) but the goal
was reached, ``F`` if the vehicle did not reach the goal cell within the step cap, the planner was trapped or
it left
the map, ``C&F`` for both.

Current directions: 2D, the angle from +x towards +y [deg].  3D (Tables III-IV), from the paper's two header
angles: ``alpha`` = "degree to X-Y plane" is the elevation out of the X-Y plane towards +z (grid z),
``beta`` =
"degree to X-Z plane" is the azimuth in the X-Y plane measured from the X-Z plane (from +x towards +y):
``u = (cos(alpha) cos(beta), cos(alpha) sin(beta), sin(alpha))``.

Maps: ``sim/paper_maps/paper2d.map`` (10 x 10, Moving AI format) and ``paper3d.3dmap`` (10 x 10 x 10), with a
few obstacles near, but not on, the optimal path (the paper's maps are only shown as figures).

``--json`` prints the tables as JSON; ``--plot DIR`` writes Figs. 7-12 style PNGs (needs ``.[plot]``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocol.mapfile import load_map
from services.planner.paper import paper_step

MAPS = Path(__file__).resolve().parent / "paper_maps"
START_2D, GOAL_2D = (2, 1), (9, 9)
START_3D, GOAL_3D = (2, 1, 1), (9, 9, 9)
SPEED_D = 1.0  # |v_d| [m/s]
K_G = 0.5
ARRIVAL_TOL = 1e-3  # the vehicle has arrived when within this of the goal's centre on every axis [m]
SPEEDS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)  # [m/s]
TABLE1_DIRECTIONS = (0.0, 45.0, 90.0, 135.0, 180.0)  # [deg]
TABLE3_ANGLES = (
    (45.0, 0.0),
    (45.0, 45.0),
    (45.0, 90.0),
    (45.0, 135.0),
    (45.0, 180.0),
    (0.0, 45.0),
    (90.0, 45.0),
    (135.0, 45.0),
    (180.0, 45.0),
)  # (to X-Y, to X-Z) [deg]
TABLE4_ANGLES = (0.0, 45.0)


@dataclass(frozen=True, slots=True, kw_only=True)
class Run:
    """One vehicle run: the planned cells and the travelled positions [m]."""

    planned: np.ndarray
    travelled: np.ndarray
    length: float  # [m]
    reached: bool
    collided: bool
    reason: str | None

    @property
    def cell(self) -> str:
        if self.reached and not self.collided:
            return f"{self.length:.4f}"
        if self.reached:
            return "C"
        return "C&F" if self.collided else "F"


def current_2d(direction_deg: float, speed: float) -> np.ndarray:
    a = math.radians(direction_deg)
    return speed * np.array([math.cos(a), math.sin(a)])


def current_3d(alpha_deg: float, beta_deg: float, speed: float) -> np.ndarray:
    a, b = math.radians(alpha_deg), math.radians(beta_deg)
    return speed * np.array([math.cos(a) * math.cos(b), math.cos(a) * math.sin(b), math.sin(a)])


def segment_touches_box(p: np.ndarray, q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Slab test: does the segment p -> q meet the closed box [lo, hi]?"""
    t0, t1 = 0.0, 1.0
    for k in range(len(p)):
        d = q[k] - p[k]
        if d == 0.0:
            if p[k] < lo[k] or p[k] > hi[k]:
                return False
            continue
        a, b = (lo[k] - p[k]) / d, (hi[k] - p[k]) / d
        if a > b:
            a, b = b, a
        t0, t1 = max(t0, a), min(t1, b)
        if t0 > t1:
            return False
    return True


def simulate(
    occ: np.ndarray,
    start: tuple[int, ...],
    goal: tuple[int, ...],
    v_cur: np.ndarray,
    compensate: bool,
    max_steps: int | None = None,
) -> Run:
    """Advance the vehicle one planning step at a time (module docstring); ``compensate`` selects CBNNP."""
    shape = np.array(occ.shape)
    obstacles = np.argwhere(occ).astype(np.float64)
    cap = int(np.count_nonzero(~occ)) if max_steps is None else max_steps
    pos = np.array(start, dtype=np.float64)
    covered = {tuple(start)}
    planned = [tuple(start)]
    travelled = [pos.copy()]
    length, collided, reason = 0.0, False, None
    reached = False
    for _ in range(cap):
        cell = tuple(int(v) for v in np.floor(pos + 0.5))
        if any(c < 0 or c >= s for c, s in zip(cell, shape, strict=False)):
            reason = "left the map"
            break
        if cell == tuple(goal) and float(np.abs(pos - goal).max()) <= ARRIVAL_TOL:
            reached = True
            break
        covered.add(cell)
        if cell == tuple(goal):
            nxt: tuple[int, ...] | None = tuple(goal)  # final approach to the goal's centre
        else:
            nxt = None if occ[cell] else paper_step(occ, cell, goal, covered, K_G)
        if nxt is None:
            reason = f"planner trapped at {cell}"
            break
        covered.add(nxt)
        if nxt != planned[-1]:
            planned.append(nxt)
        d = np.array(nxt, dtype=np.float64) - pos
        dist = float(np.sqrt(d @ d))
        v_d = SPEED_D * d / dist  # desired velocity [m/s]
        dt = dist / SPEED_D  # [s]
        v_cmd = v_d - v_cur if compensate else v_d  # eqs. (4)-(5): v_plan = v_d - v_cur
        new = pos + (v_cmd + v_cur) * dt  # over-ground motion [m]
        if compensate:
            new = np.array(nxt, dtype=np.float64)  # v_plan + v_cur = v_d exactly: lands on the cell centre
        for ob in obstacles:
            if segment_touches_box(pos, new, ob - 0.5, ob + 0.5):
                collided = True
                break
        step = new - pos
        length += float(np.sqrt(step @ step))
        pos = new
        travelled.append(pos.copy())
    else:
        reason = f"did not reach the goal within {cap} steps"
    return Run(
        planned=np.array(planned),
        travelled=np.array(travelled),
        length=length,
        reached=reached,
        collided=collided,
        reason=None if reached else reason,
    )


def table(n: int) -> dict[str, object]:
    """Columns and CBNNP/BNNP runs of Table ``n`` (1-4)."""
    if n in (1, 2):
        occ, start, goal = load_map(MAPS / "paper2d.map"), START_2D, GOAL_2D
    else:
        occ, start, goal = load_map(MAPS / "paper3d.3dmap"), START_3D, GOAL_3D
    if n == 1:
        cols = [f"{d:g}" for d in TABLE1_DIRECTIONS]
        currents = [current_2d(d, 0.05) for d in TABLE1_DIRECTIONS]
        header = "Direction of currents (deg)"
    elif n == 2:
        cols = [f"{s:g}" for s in SPEEDS]
        currents = [current_2d(0.0, s) for s in SPEEDS]
        header = "Velocity of currents (m/s)"
    elif n == 3:
        cols = [f"{a:g}/{b:g}" for a, b in TABLE3_ANGLES]
        currents = [current_3d(a, b, 0.05) for a, b in TABLE3_ANGLES]
        header = "Degree to X-Y plane / degree to X-Z plane"
    elif n == 4:
        cols = [f"{s:g}" for s in SPEEDS]
        currents = [current_3d(*TABLE4_ANGLES, s) for s in SPEEDS]
        header = "Velocity of currents (m/s)"
    else:
        raise ValueError(f"table {n} does not exist; choose 1, 2, 3 or 4")
    runs = {
        name: [simulate(occ, start, goal, c, comp) for c in currents]
        for name, comp in (("CBNNP", True), ("BNNP", False))
    }
    return {
        "table": n,
        "header": header,
        "columns": cols,
        "runs": runs,
        "occupancy": occ,
        "start": start,
        "goal": goal,
        "currents": currents,
    }


def format_table(t: dict[str, object]) -> str:
    cols = list(t["columns"])  # type: ignore[call-overload]
    runs: dict[str, list[Run]] = t["runs"]  # type: ignore[assignment]
    roman = {1: "I", 2: "II", 3: "III", 4: "IV"}[t["table"]]  # type: ignore[index]
    width = max(8, *(len(c) for c in cols))
    lines = [f"TABLE {roman}. {t['header']}", "".join(f"{'':8}") + "".join(f"{c:>{width + 1}}" for c in cols)]
    for name, rs in runs.items():
        lines.append(f"{name:8}" + "".join(f"{r.cell:>{width + 1}}" for r in rs))
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim.paper", description="Reproduce the paper's Tables I-IV.")
    p.add_argument("--table", type=int, choices=(1, 2, 3, 4), help="one table (default: all)")
    p.add_argument("--json", action="store_true", help="machine-readable tables")
    p.add_argument("--plot", metavar="DIR", help="write Figs. 7-12 style PNGs to DIR (needs matplotlib)")
    args = p.parse_args(argv)
    numbers = [args.table] if args.table else [1, 2, 3, 4]
    tables = [table(n) for n in numbers]
    if args.json:
        print(
            json.dumps(
                [
                    {
                        "table": t["table"],
                        "header": t["header"],
                        "columns": t["columns"],
                        "rows": {name: [r.cell for r in rs] for name, rs in t["runs"].items()},
                    }  # type: ignore
                    for t in tables
                ],
                indent=1,
            )
        )
    else:
        print("\n\n".join(format_table(t) for t in tables))
    if args.plot:
        try:
            from sim import paper_plot
        except ImportError as exc:
            print(f"sim.paper: error: --plot needs matplotlib (pip install .[plot]): {exc}", file=sys.stderr)
            return 2
        for path in paper_plot.write_figures(tables, Path(args.plot)):
            print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
