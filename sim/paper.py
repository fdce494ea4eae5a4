"""Reproduction of Zhu & Yang's idealised experiment, Tables I-IV (``python -m sim.paper``).

Each planning step (Sec. II-C, Fig. 4, Algorithm 1):

1. The network steps from its current neuron ``n`` (eqs. (1)-(3), method ``paper``, with the covered set) to
   the next neuron ``m``.
2. The desired velocity is the grid move at the desired speed, ``v_d = |v_d| (m - n) / |m - n|`` with
   ``|v_d| = 1 m/s``, for ``dt = |m - n| / |v_d|`` = 1, sqrt(2) or sqrt(3) s.
3. Over ground the vehicle moves ``(v_cmd + v_cur) dt``:

   * BNNP commands ``v_cmd = v_d`` (the current is ignored), so every step adds ``v_cur dt`` to the deviation
     from the grid path and the deviation accumulates (Fig. 4(a));
   * CBNNP commands ``v_cmd = v_plan = v_d - v_cur`` (eqs. (4)-(5)), so ``(v_plan + v_cur) dt = m - n``: it
     moves along the grid move (to rounding) and stays on the network's (optimal) path (Fig. 4(b)).

   Both are integrated the same way, ``pos += (v_cmd + v_cur) dt``; the current is constant during a step.

4. The network's current neuron becomes the neuron the vehicle is actually in, the cell nearest its position
   (cells are unit squares / cubes centred on integer coordinates).  The vehicle keeps whatever offset it has
   inside that cell: the neuron holds "the wrong location information" and passes it on to the next step
   (Sec. III-A, obstacle occupied ratios), and once the offset exceeds half a cell the chain of neurons
   itself deviates.

Arrival: the network's neuron is the goal; the vehicle then steers at ``|v_d|`` straight at the goal's centre
(BNNP still drifting by ``v_cur dt``) until it is within ``ARRIVAL_TOLERANCE`` (0.25 m) of it, so a run that
drifts short of the goal pays for the rest of the way. Travelled length = sum of the actual displacements [m].
A table cell prints the length (4 decimals) if the vehicle arrived without collision; ``C`` if it arrived
but a travelled segment touched an obstacle cell (closed unit square / cube) -- the run continues after a
collision, as the paper's BNNP trajectories cross obstacles; ``F`` if it did not arrive: it left the map, the
network had no move (the vehicle's neuron is an obstacle, or a dead end), or ``MAX_STEPS`` planning steps
passed; ``C&F`` for both.

Coordinates: the paper's maps are 10 x 10 (x 10) with coordinates 1..10, so its origin (2,1) / (2,1,1) and
destination (9,9) / (9,9,9) are the cells (1,0) / (1,0,0) and (8,8) / (8,8,8) of the 0-based map arrays;
so the destination has one free row / column (layer) beyond it.

Current directions: 2D, the angle from +x towards +y [deg].  3D (Tables III-IV), from the paper's two header
angles: ``alpha`` = "degree to X-Y plane" is the elevation out of the X-Y plane towards +z, ``beta`` = "degree
to X-Z plane" is the azimuth in the X-Y plane measured from the X-Z plane (from +x towards +y):
``u = (cos(alpha) cos(beta), cos(alpha) sin(beta), sin(alpha))``.

Maps: ``sim/paper_maps/paper2d.map`` (10 x 10, Moving AI format) and ``paper3d.3dmap`` (10 x 10 x 10), with
obstacles near, but not on, the optimal path (the paper's maps are only shown as figures).

``--json`` prints the tables as JSON; ``--plot DIR`` writes Figs. 7-12 style PNGs (needs ``.[plot]``).

``--loop sim`` flies the same tables in the closed loop instead (the real router, planner, estimator,
controller and simulator as processes): that runner is ``python -m bench.paper_loop`` (it needs the
stack harness of ``bench/``, a layer above ``sim``), and ``--loop sim`` hands it the other options by
running it as a program, without importing it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from protocol.mapfile import load_map
from protocol.messages import ARRIVAL_TOLERANCE
from services.planner.paper import paper_step
from sim.currents import direction_vector

MAPS = Path(__file__).resolve().parent / "paper_maps"
PAPER_START_2D, PAPER_GOAL_2D = (2, 1), (9, 9)  # the paper's coordinates, 1..10 on each axis
PAPER_START_3D, PAPER_GOAL_3D = (2, 1, 1), (9, 9, 9)
START_2D, GOAL_2D = tuple(c - 1 for c in PAPER_START_2D), tuple(c - 1 for c in PAPER_GOAL_2D)  # cell indices
START_3D, GOAL_3D = tuple(c - 1 for c in PAPER_START_3D), tuple(c - 1 for c in PAPER_GOAL_3D)
SPEED_D = 1.0  # |v_d| [m/s]
K_G = 0.5
MAX_STEPS = 24  # planning steps before a run counts as F (3x the 8 moves of the optimal paths)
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
    """The paper's 2D current [m/s]: ``speed`` towards ``direction_deg`` (from +x towards +y)."""
    return speed * direction_vector(2, direction_deg)


def current_3d(alpha_deg: float, beta_deg: float, speed: float) -> np.ndarray:
    """The paper's 3D current [m/s]: elevation ``alpha_deg`` (towards +z), azimuth ``beta_deg``."""
    return speed * direction_vector(3, beta_deg, alpha_deg)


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


def _touches_obstacle(p: np.ndarray, q: np.ndarray, obstacles: np.ndarray) -> bool:
    return any(segment_touches_box(p, q, ob - 0.5, ob + 0.5) for ob in obstacles)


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
    cap = MAX_STEPS if max_steps is None else max_steps
    goal_c = np.array(goal, dtype=np.float64)
    pos = np.array(start, dtype=np.float64)
    neuron = tuple(start)
    covered = {neuron}
    planned = [neuron]
    travelled = [pos.copy()]
    length, collided, reached, reason = 0.0, False, False, None
    for _ in range(cap):
        if neuron == tuple(goal):
            home = goal_c - pos  # final approach: aim at the goal's centre [m]
            if float(np.sqrt(home @ home)) <= ARRIVAL_TOLERANCE:
                reached = True
                break
            d = home
        else:
            nxt = paper_step(occ, neuron, goal, covered, K_G)  # eqs. (1)-(3) from the believed neuron
            if nxt is None:
                reason = (
                    f"the network has no move from the obstacle neuron {neuron}"
                    if occ[neuron]
                    else f"planner trapped at {neuron}"
                )
                break
            covered.add(nxt)
            d = np.array(nxt, dtype=np.float64) - np.array(neuron, dtype=np.float64)  # grid move [m]
        dist = float(np.sqrt(d @ d))
        v_d = SPEED_D * d / dist  # desired velocity [m/s]
        dt = dist / SPEED_D  # step duration [s]
        v_cmd = v_d - v_cur if compensate else v_d  # eqs. (4)-(5): v_plan = v_d - v_cur
        new = pos + (v_cmd + v_cur) * dt  # over-ground motion [m]: the command and the current add
        if _touches_obstacle(pos, new, obstacles):
            collided = True
        step = new - pos
        length += float(np.sqrt(step @ step))
        pos = new
        travelled.append(pos.copy())
        cell = tuple(int(v) for v in np.floor(pos + 0.5))  # the neuron the vehicle is actually in
        if any(c < 0 or c >= s for c, s in zip(cell, shape, strict=True)):
            reason = "left the map"
            break
        neuron = cell
        covered.add(neuron)
        if neuron != planned[-1]:
            planned.append(neuron)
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


def table(n: int, occ: np.ndarray | None = None) -> dict[str, object]:
    """Columns and CBNNP/BNNP runs of Table ``n`` (1-4), on the shipped map or on ``occ``."""
    if n in (1, 2):
        start, goal = START_2D, GOAL_2D
        occ = load_map(MAPS / "paper2d.map") if occ is None else occ
    else:
        start, goal = START_3D, GOAL_3D
        occ = load_map(MAPS / "paper3d.3dmap") if occ is None else occ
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


LOOP_RUNNER = "bench.paper_loop"  # the closed-loop runner (a program: sim does not import bench)


def main(argv: Sequence[str] | None = None) -> int:
    args_in = list(sys.argv[1:] if argv is None else argv)
    if any(a == "--loop" or a.startswith("--loop=") for a in args_in):
        return _loop(args_in)
    p = argparse.ArgumentParser(prog="python -m sim.paper", description="Reproduce the paper's Tables I-IV.",
                                epilog=f"--loop sim: the tables in the closed loop (python -m {LOOP_RUNNER} "
                                       "--help)")
    p.add_argument("--table", type=int, choices=(1, 2, 3, 4), help="one table (default: all)")
    p.add_argument("--json", action="store_true", help="machine-readable tables")
    p.add_argument("--plot", metavar="DIR", help="write Figs. 7-12 style PNGs to DIR (needs matplotlib)")
    args = p.parse_args(args_in)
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


def _loop(argv: list[str]) -> int:
    """``--loop sim``: run ``python -m bench.paper_loop`` with the same options in this process's place."""
    root = Path(__file__).resolve().parents[1]
    if not (root / "bench" / "paper_loop.py").is_file():
        print(f"sim.paper: error: --loop needs the checkout's bench/ ({LOOP_RUNNER} not found under {root})",
              file=sys.stderr)
        return 2
    sys.stdout.flush()
    sys.stderr.flush()
    path = os.pathsep.join(p for p in (str(root), os.environ.get("PYTHONPATH", "")) if p)
    os.execve(sys.executable, [sys.executable, "-m", LOOP_RUNNER, *argv], {**os.environ, "PYTHONPATH": path})
    return 0  # not reached


if __name__ == "__main__":
    sys.exit(main())
