"""The paper's Tables I-IV in the closed loop (``python -m bench.paper_loop``, also
``python -m sim.paper --loop sim``).

``python -m sim.paper`` moves an idealised vehicle one planning step at a time. Here every cell is a real
flight: the router, planner, estimator, controller and the project's simulator (its ArduSub emulator) run
as processes on loopback (``bench.support.harness``); the current is the estimator's estimate, not given.
The vehicle is the paper's (``[vehicle] velocity_semantics = "water_relative"``: a velocity through the
water, the current added), desired speed 1 m/s (the paper's ``|v_d|``), top speed 2 m/s through the water
(``[vehicle] max_speed``, the controller's ``--max-speed``), on the paper's maps (``sim/paper_maps/``, cell
size 1 m; the 3D volume 1 m below the surface) from the paper's start to its destination.

Rows: ``CBNNP`` (the controller compensates, ``v_plan = v_d - v_cur``, the default), ``BNNP`` (scenario
``[controller] compensation = false``, the controller's ``--no-compensation``: ``v_d`` as is) and
``CBNNP-time`` (compensated, the goal asks the planner for the fastest path in the estimated current,
``Goal.cost = "time"``). The cell's numbers are those of :mod:`sim.paper_cells`: the mark (travelled length
or C / F / C&F), the first plan's length, the largest TRUE cross-track (``uuv/{v}/sim/truth`` against the
first plan), travelled / planned, the time from acceptance to arrival and the energy proxy
``sum |v_water|^3 dt``.

One stack per table: the simulator and the estimator are restarted for each cell (the vehicle back at
the start, the new column's current; a fresh estimate), the controller once per row. Before each flight
the vehicle holds at the start (a goal there) until the estimate is within 0.05 m/s of the truth.

``--loop ardusub`` flies the same cells on ArduPilot's ArduSub SITL (:mod:`bench.paper_loop_ardusub`;
docs/paper.md, "On ArduSub SITL").
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench.support.harness import Stack, running, scenario_toml, wait_for
from bench.support.missions import converged_current, restart_sim
from protocol import keys
from protocol.codec import encode
from protocol.mapfile import load_map
from protocol.messages import Goal
from sim import paper
from sim.paper_cells import Cell, cell, format_table, targets, track_length

ROWS = ("CBNNP", "BNNP", "CBNNP-time")
#: ``--loop``: the vehicle's name in the tables' titles (``ardusub``: :mod:`bench.paper_loop_ardusub`)
LOOP_VEHICLE = {"sim": "simulator", "ardusub": "ArduSub SITL"}
ROW_COMPENSATION = {"CBNNP": True, "BNNP": False, "CBNNP-time": True}
ROW_COST = {"CBNNP": None, "BNNP": None, "CBNNP-time": "time"}
ORIGIN_3D = [0.0, 0.0, 1.0]  # [m] the 3D volume's cell (0, 0, 0) 1 m below the surface
FLIGHT_TIMEOUT = 30.0  # [s] a flight that has not arrived by then is F (the optimal paths take 12-16 s)
SPEED = 1.0  # [m/s] the paper's |v_d|
MAX_SPEED = 2.0  # [m/s] the vehicle's top speed through the water


@dataclass(frozen=True, slots=True)
class Column:
    label: str
    speed: float  # [m/s]
    direction_deg: float
    elevation_deg: float = 0.0


def columns(n: int) -> tuple[str, list[Column]]:
    """Table ``n``'s header and columns (the currents of ``sim.paper``)."""
    if n == 1:
        return "Direction of currents (deg)", [Column(f"{d:g}", 0.05, d) for d in paper.TABLE1_DIRECTIONS]
    if n == 2:
        return "Velocity of currents (m/s)", [Column(f"{s:g}", s, 0.0) for s in paper.SPEEDS]
    if n == 3:
        return ("Degree to X-Y plane / degree to X-Z plane",
                [column_3d(f"{a:g}/{b:g}", 0.05, a, b) for a, b in paper.TABLE3_ANGLES])
    if n == 4:
        a, b = paper.TABLE4_ANGLES
        return "Velocity of currents (m/s)", [column_3d(f"{s:g}", s, a, b) for s in paper.SPEEDS]
    raise ValueError(f"table {n} does not exist; choose 1, 2, 3 or 4")


def column_3d(label: str, speed: float, alpha_deg: float, beta_deg: float) -> Column:
    """The paper's 3D current (``sim.paper.current_3d``: elevation ``alpha``, azimuth ``beta``) as a
    scenario's direction and elevation; a scenario's elevation lies in [-90, 90] deg, so an ``alpha``
    beyond 90 deg (Table III's 135 and 180) is the same vector as elevation ``180 - alpha`` towards
    ``beta + 180``."""
    if alpha_deg > 90.0:
        return Column(label, speed, (beta_deg + 180.0) % 360.0, 180.0 - alpha_deg)
    return Column(label, speed, beta_deg, alpha_deg)


@dataclass(frozen=True, slots=True)
class Geometry:
    """A table's map in the scenario's terms [m]."""

    size: list[int]
    obstacles: list[list[int]]
    start: list[float]
    goal: list[float]
    origin: list[float] | None
    occupancy: np.ndarray

    @property
    def bounds(self) -> list[tuple[float, float]]:
        o = self.origin or [0.0] * len(self.size)
        return [(o[k] - 0.5, o[k] + self.size[k] - 0.5) for k in range(len(self.size))]


def geometry(n: int) -> Geometry:
    if n in (1, 2):
        occ = load_map(paper.MAPS / "paper2d.map")
        start, goal, origin = paper.START_2D, paper.GOAL_2D, None
    else:
        occ = load_map(paper.MAPS / "paper3d.3dmap")
        start, goal, origin = paper.START_3D, paper.GOAL_3D, ORIGIN_3D
    o = origin or [0.0] * occ.ndim
    return Geometry(size=list(occ.shape), obstacles=np.argwhere(occ).astype(int).tolist(),
                    start=[float(s) + o[k] for k, s in enumerate(start)],
                    goal=[float(g) + o[k] for k, g in enumerate(goal)], origin=origin, occupancy=occ)


def write_scenario(tmp: Path, name: str, g: Geometry, col: Column, compensation: bool) -> Path:
    path = tmp / f"{name}.toml"
    path.write_text(scenario_toml(size=g.size, obstacles=g.obstacles, start=g.start, current_speed=col.speed,
                                  direction_deg=col.direction_deg, elevation_deg=col.elevation_deg,
                                  compensation=compensation, speed=SPEED, velocity_semantics="water_relative",
                                  map_origin=g.origin, extra="[sim]\nekf_delay_s = 0.3\n")
                    .replace("max_speed = 2.0", f"max_speed = {MAX_SPEED}"))
    return path


@dataclass(frozen=True, slots=True)
class Flight:
    """What one flight left behind: its cell, the first plan and the true track."""

    cell: Cell
    plan: list[tuple[float, ...]]
    track: list[tuple[float, ...]]
    collisions: list[tuple[float, ...]]
    current: tuple[float, ...]


def send_goal(st: Stack, position: Sequence[float], goal_id: str, cost: str | None = None) -> None:
    st.put(keys.goal(st.vehicle), encode(Goal(stamp=time.time(), position=tuple(position), id=goal_id,
                                              cost=cost)))


def hold_at_start(st: Stack, g: Geometry, goal_id: str, timeout: float = 12.0) -> list[str]:
    """A goal at the start (engages the vehicle), then the estimate settled (within 0.05 m/s); what did
    not happen within ``timeout`` [s] each (BNNP's hold, uncompensated, may sit outside the arrival
    tolerance in a strong current) is returned as a note and the flight goes ahead."""
    notes = []
    n_ev = len(st.rec.snapshot("events"))
    send_goal(st, g.start, goal_id)
    try:
        st.wait_event("goal_reached", goal_id, timeout=timeout, since=n_ev)
    except AssertionError:
        notes.append(f"hold at the start not reached within {timeout:g} s")
    try:
        wait_for(lambda: converged_current(st), timeout, "the current estimate to converge")
    except AssertionError:
        notes.append(f"estimate not within 0.05 m/s of the truth after {timeout:g} s")
    return notes


def fly(st: Stack, g: Geometry, goal_id: str, cost: str | None, timeout: float = FLIGHT_TIMEOUT) -> Flight:
    """One flight from wherever the vehicle holds to the table's destination (module docstring)."""
    n_ev = len(st.rec.snapshot("events"))
    n_truth = len(st.rec.snapshot("truth"))
    send_goal(st, g.goal, goal_id, cost)
    # a first "time" goal may compile the planner's directed kernels before its acceptance
    accepted = st.wait_event("goal_accepted", goal_id, timeout=60, since=n_ev)
    plan = wait_for(lambda: next((p for p in st.rec.snapshot("plans") if p.goal_id == goal_id), None),
                    10, "the plan")
    ndim = len(g.size)

    def ended() -> tuple[str, float] | None:
        st.check_running()
        for e in st.rec.snapshot("events")[n_ev:]:
            if e.goal_id == goal_id and e.kind in ("goal_reached", "no_path", "goal_rejected"):
                return e.kind, e.stamp
        truth = st.rec.snapshot("truth")
        if len(truth) > n_truth and any(not lo <= p <= hi for p, (lo, hi)
                                        in zip(truth[-1].position[:ndim], g.bounds, strict=True)):
            return "left the map", truth[-1].stamp
        return None

    deadline = time.monotonic() + timeout
    while (end := ended()) is None and time.monotonic() < deadline:
        time.sleep(0.05)
    outcome, t_end = end if end is not None else (f"not arrived within {timeout:g} s", time.time())
    truth = [t for t in st.rec.snapshot("truth")[n_truth:] if accepted.stamp <= t.stamp <= t_end]
    samples = [(t.stamp, tuple(t.position[:ndim]),
                None if t.water_velocity is None else tuple(t.water_velocity[:ndim]), t.collided)
               for t in truth]
    waypoints = [tuple(w[:ndim]) for w in plan.waypoints]
    reached = outcome == "goal_reached"
    c = cell(waypoints, samples, reached=reached, t_accepted=accepted.stamp, t_end=t_end,
             failure=None if reached else outcome, bounds=g.bounds)
    if outcome != "goal_reached":  # stop the vehicle: a hold where it is
        send_goal(st, truth[-1].position[:ndim] if truth else g.start, f"{goal_id}-stop")
    return Flight(cell=c, plan=waypoints, track=[s[1] for s in samples],
                  collisions=[s[1] for s in samples if s[3]],
                  current=tuple(truth[-1].current) if truth else ())


def run_table(n: int, tmp: Path, *, cols: Sequence[int] | None = None, rows: Sequence[str] = ROWS,
              log=print, flight_timeout: float = FLIGHT_TIMEOUT, hold_timeout: float = 12.0
              ) -> dict[str, object]:
    """Every selected cell of Table ``n`` (``cols``: 0-based column indices; None: all) on one stack;
    a flight not arrived after ``flight_timeout`` [s] is F; :func:`hold_at_start` waits ``hold_timeout``."""
    header, all_cols = columns(n)
    idx = list(range(len(all_cols))) if cols is None else list(cols)
    g = geometry(n)
    order = sorted(rows, key=lambda r: not ROW_COMPENSATION[r])  # the compensated rows first
    flights: dict[str, list[Flight | None]] = {r: [None] * len(idx) for r in rows}
    base = write_scenario(tmp, f"t{n}-base", g, all_cols[idx[0]], ROW_COMPENSATION[order[0]])
    with running(tmp, base) as st:
        compensation = ROW_COMPENSATION[order[0]]
        for row in order:
            for k, ci in enumerate(idx):
                col = all_cols[ci]
                name = f"t{n}-{row}-{ci}".lower()
                scen = write_scenario(tmp, name, g, col, ROW_COMPENSATION[row])
                if ROW_COMPENSATION[row] != compensation:  # the controller reads [controller] compensation
                    st.scenario = scen
                    st.stop("controller")
                    st.start("controller")
                    st.wait_alive()
                    compensation = ROW_COMPENSATION[row]
                t0 = time.monotonic()
                restart_sim(st, scen)
                notes = hold_at_start(st, g, f"{name}-hold", timeout=hold_timeout)
                try:
                    f = fly(st, g, name, ROW_COST[row], timeout=flight_timeout)
                except AssertionError as exc:  # no acceptance or no plan: an F with the reason
                    st.check_running()
                    f = Flight(cell=Cell(planned=math.nan, travelled=0.0, reached=False, collided=False,
                                         cross_track=math.nan, duration=math.nan, energy=math.nan,
                                         failure=str(exc)), plan=[], track=[], collisions=[], current=())
                flights[row][k] = f
                log(cell_line(n, col, row, f.cell, notes, time.monotonic() - t0))
    return {"table": n, "header": header, "columns": [all_cols[i].label for i in idx],
            "currents": [all_cols[i] for i in idx], "flights": flights, "geometry": g}


def cell_line(n: int, col: Column, row: str, c: Cell, notes: Sequence[str], wall: float) -> str:
    """The progress line of one flown cell."""
    return (f"table {n} column {col.label} {row}: {c.mark} (planned {c.planned:.3f} m, travelled "
            f"{c.travelled:.3f} m, xt {c.cross_track:.3f} m, {c.duration:.1f} s, E {c.energy:.2f}"
            f"{''.join(', ' + x for x in [*notes, c.failure] if x)}; {wall:.0f} s wall)")


def table_text(t: dict[str, object]) -> str:
    roman = {1: "I", 2: "II", 3: "III", 4: "IV"}[int(t["table"])]  # type: ignore[call-overload]
    flights: dict[str, list[Flight | None]] = t["flights"]  # type: ignore[assignment]
    rows = {r: [None if f is None else f.cell for f in fs] for r, fs in flights.items()}
    vehicle = LOOP_VEHICLE[str(t.get("loop", "sim"))]
    body = format_table(f"TABLE {roman} (closed loop, {vehicle}). {t['header']}",
                        t["columns"], rows)  # type: ignore[arg-type]
    return body + "\n" + "\n".join(targets(rows))


def _indices(text: str | None, n_max: int, what: str) -> list[int] | None:
    if text is None:
        return None
    try:
        out = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"{what} must be comma-separated numbers, got {text!r}") from None
    bad = [x for x in out if not 1 <= x <= n_max]
    if bad or not out:
        raise ValueError(f"{what} {text!r}: choose from 1..{n_max}")
    return out


def check_ardusub() -> None:
    """``--loop ardusub``'s precondition: ``$ARDUSUB_SITL`` set."""
    from bench.support.harness import ardusub_binary
    if ardusub_binary() is None:
        raise ValueError("--loop ardusub needs $ARDUSUB_SITL: an ArduSub SITL binary")


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.paper_loop",
                                description="The paper's Tables I-IV flown by the real stack on the "
                                            "simulator or on ArduSub SITL.")
    p.add_argument("--loop", choices=tuple(LOOP_VEHICLE), default="sim",
                   help="the vehicle: the project's simulator, or ArduSub SITL ($ARDUSUB_SITL)")
    p.add_argument("--tables", help="comma-separated table numbers 1-4 (default: all)")
    p.add_argument("--columns", help="comma-separated 1-based column numbers of each table (default: all)")
    p.add_argument("--rows", help=f"comma-separated rows of {', '.join(ROWS)} (default: all)")
    p.add_argument("--json", metavar="FILE", help="also write the cells (and tracks) as JSON")
    p.add_argument("--plot", metavar="DIR", help="write Figs. 7-12 style PNGs to DIR (needs matplotlib)")
    p.add_argument("--from-json", metavar="FILE", help="fly nothing: print (and --plot) the tables of an "
                   "earlier --json FILE")
    args = p.parse_args(argv)
    try:
        tables = _indices(args.tables, 4, "--tables") or [1, 2, 3, 4]
        if args.loop == "ardusub" and not args.from_json:
            check_ardusub()
        if args.columns is not None:  # checked against the smallest selected table before flying
            _indices(args.columns, min(len(columns(n)[1]) for n in tables), "--columns")
    except ValueError as exc:
        print(f"paper_loop: error: {exc}", file=sys.stderr)
        return 2
    rows = tuple(ROWS) if args.rows is None else tuple(r.strip() for r in args.rows.split(",") if r.strip())
    if not rows or any(r not in ROWS for r in rows):
        print(f"paper_loop: error: --rows {args.rows!r}: choose from {', '.join(ROWS)}", file=sys.stderr)
        return 2
    if args.plot:
        try:
            from sim import paper_plot
        except ImportError as exc:
            print(f"paper_loop: error: --plot needs matplotlib (pip install .[plot]): {exc}", file=sys.stderr)
            return 2
    if args.from_json:
        try:
            results = [_from_json(t) for t in json.loads(Path(args.from_json).read_text())]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"paper_loop: error: --from-json {args.from_json}: {exc}", file=sys.stderr)
            return 2
        for t in results:
            print(table_text(t) + "\n")
        if args.plot:
            for path in paper_plot.write_loop_figures(results, Path(args.plot)):
                print(f"wrote {path}", file=sys.stderr)
        return 0
    t_start = time.monotonic()
    results = []
    with tempfile.TemporaryDirectory(prefix="paper-loop-") as d:
        for n in tables:
            n_cols = len(columns(n)[1])
            cols = _indices(args.columns, n_cols, "--columns")  # checked above
            cols = None if cols is None else [c - 1 for c in cols]
            tmp = Path(d) / f"table{n}"
            tmp.mkdir()
            runner = run_table
            if args.loop == "ardusub":
                from bench import paper_loop_ardusub
                runner = paper_loop_ardusub.run_table
            results.append(runner(n, tmp, cols=cols, rows=rows,
                                  log=lambda s: print(s, file=sys.stderr, flush=True)))
            print(table_text(results[-1]) + "\n", flush=True)
            if args.json:  # after every table: a later table's failure keeps the earlier ones
                Path(args.json).write_text(json.dumps([_as_json(t) for t in results], indent=1))
    print(f"wall time {time.monotonic() - t_start:.0f} s", flush=True)
    if args.plot:
        for path in paper_plot.write_loop_figures(results, Path(args.plot)):
            print(f"wrote {path}", file=sys.stderr)
    return 0


def _as_json(t: dict[str, object]) -> dict[str, object]:
    flights: dict[str, list[Flight | None]] = t["flights"]  # type: ignore[assignment]
    return {"table": t["table"], "loop": t.get("loop", "sim"), "header": t["header"], "columns": t["columns"],
            "rows": {r: [None if f is None else {**f.cell.as_dict(), "plan": f.plan, "track": f.track,
                                                 "collisions": f.collisions, "current": f.current}
                         for f in fs]
                     for r, fs in flights.items()}}


def _from_json(d: dict) -> dict[str, object]:
    n = int(d["table"])
    header, all_cols = columns(n)
    by_label = {c.label: c for c in all_cols}
    flights = {}
    for r, fs in d["rows"].items():
        flights[r] = [None if f is None else Flight(
            # the travelled length again from the stored track, by today's rule (paper_cells.track_length)
            cell=Cell(planned=f["planned"],
                      travelled=track_length(f["track"]) if f["track"] else f["travelled"],
                      reached=f["reached"],
                      collided=f["collided"], cross_track=f["cross_track"], duration=f["time"],
                      energy=f["energy"], remaining=f["remaining"], failure=f["failure"]),
            plan=[tuple(w) for w in f["plan"]], track=[tuple(p) for p in f["track"]],
            collisions=[tuple(p) for p in f["collisions"]], current=tuple(f.get("current", ())))
            for f in fs]
    loop = str(d.get("loop", "sim"))
    if loop not in LOOP_VEHICLE:
        raise ValueError(f"loop {loop!r}: choose from {', '.join(LOOP_VEHICLE)}")
    return {"table": n, "header": header, "columns": list(d["columns"]),
            "currents": [by_label[c] for c in d["columns"]], "flights": flights, "geometry": geometry(n),
            "loop": loop}


if __name__ == "__main__":
    sys.exit(main())
