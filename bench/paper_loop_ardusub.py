"""The paper's Tables I-IV in the closed loop on ArduPilot's ArduSub SITL
(``python -m bench.paper_loop --loop ardusub``; docs/paper.md, "On ArduSub SITL").

The same cells as :mod:`bench.paper_loop` (its ``fly`` and :mod:`sim.paper_cells`), with the firmware as
the vehicle: ONE SITL and one stack per table (ArduSub refuses GUIDED for ~40 s after boot, so it boots
once, at :data:`~bench.support.harness.BOOT_SPEEDUP`, then runs at real time). Between cells the
current is changed at run time (:func:`~bench.support.harness.set_current`, PARAM_SET of
SIM_WIND_SPD/DIR; the defaults file keeps SIM_WIND_T = 1) and the vehicle is flown back to the start
with a goal there and held until it is still there (:func:`hold_settled`). The current the stack uses
is the estimator's (``--semantics over_ground``: the thrust model on the motor outputs). ArduSub's
GUIDED tracks over-ground velocity, so the controller runs ``--velocity-semantics over_ground``
(``deploy.launch --sitl ardusub``'s choice): the autopilot's own
loop rejects the current, and the rows are

- ``CBNNP``: compensation on: the controller sends the feasible over-ground velocity ``s * v_d`` (the
  current enters through the feasibility scale ``s``, the uncertainty slow-down and the plan);
- ``BNNP``: ``--no-compensation``: ``v_d`` as is. On this vehicle that is NOT the paper's drifting
  baseline: ArduSub's velocity loop holds ``v_d`` over ground anyway (docs/velocity-semantics.md);
- ``CBNNP-time``: compensated, the goal asks for the fastest path in the estimated current.

Positions on the bus are in the SITL's local frame (the start at 0); the flights are stored in the
map's frame (:func:`to_map`) so that tables, JSON and figures read as the emulator's. In 3D the current
has its vertical part (SIM_WIND_DIR_Z, :func:`~bench.support.harness.set_current_3d`); the vehicle boots
at the surface, which is the start's depth in the local frame.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from bench.paper_loop import (
    MAX_SPEED,
    ROW_COMPENSATION,
    ROW_COST,
    ROWS,
    SPEED,
    Column,
    Flight,
    Geometry,
    cell_line,
    columns,
    fly,
    geometry,
    hold_at_start,
)
from bench.support.harness import (
    BOOT_SPEEDUP,
    SitlLink,
    Stack,
    ardusub_binary,
    engage_at_start,
    scenario_toml,
    set_current,
    set_current_3d,
    wait_for,
)
from protocol import vehicle_session as vs
from protocol.mavlink import companion as ml_comp
from sim.paper_cells import Cell

#: [s] a flight not arrived by then is F (ArduSub's over-ground loop is slower than the emulator's
#: water-relative vehicle: the 10.9 m paths take 14-20 s)
FLIGHT_TIMEOUT = 45.0
#: [s] the flight back to the start and the estimate's settling, each
HOLD_TIMEOUT = 30.0
TABLES = (1, 2, 3, 4)
#: [s] the least time the vehicle holds in a column's current before the flight: ArduSub's velocity
#: loop absorbs a new current with its integrator, over seconds (the flight back to the start gives
#: every cell but a table's first this and more)
SETTLE_S = 5.0
#: the hold at the start is settled when the navigation has stayed within HOLD_RADIUS [m] of the start
#: and below HOLD_SPEED [m/s] for HOLD_STILL_S [s]: a current set while the vehicle holds first pushes
#: it off the start, and its velocity loop's integrator takes 10-20 s to take the current's drag over
#: (docs/paper.md, "The first flight after a boot")
HOLD_RADIUS = 0.1
HOLD_SPEED = 0.05
HOLD_STILL_S = 2.0
#: [m/s] ArduSub SITL's top speed through the water (vectored frame, thrust-limited; measured with
#: bench/bench_sitl_step.py, docs/velocity-semantics.md)
SITL_TOP_SPEED = 1.98


def local_geometry(g: Geometry) -> Geometry:
    """``g`` in the SITL's local frame, where the start is 0: start, goal and origin minus the start
    (the bounds follow from the origin)."""
    s = g.start
    o = g.origin or [0.0] * len(g.size)
    return replace(g, start=[0.0] * len(s), goal=[a - b for a, b in zip(g.goal, s, strict=True)],
                   origin=[a - b for a, b in zip(o, s, strict=True)])


def to_map(f: Flight, start: Sequence[float]) -> Flight:
    """A flight recorded in the local frame moved into the map's (plus ``start``)."""
    def mv(points: Sequence[Sequence[float]]) -> list[tuple[float, ...]]:
        return [tuple(float(p) + s for p, s in zip(pt, start, strict=False)) for pt in points]
    return replace(f, plan=mv(f.plan), track=mv(f.track), collisions=mv(f.collisions))


def through_water_needed(speed: float, current: float, direction_deg: float,
                         path_deg: float) -> float:
    """The speed through the water [m/s] that ``speed`` over ground along ``path_deg`` needs in a
    current of ``current`` [m/s] towards ``direction_deg``: ``|v_d - v_cur|``."""
    a, c = math.radians(path_deg), math.radians(direction_deg)
    return math.hypot(speed * math.cos(a) - current * math.cos(c),
                      speed * math.sin(a) - current * math.sin(c))


def scenario(tmp: Path, name: str, g: Geometry) -> Path:
    """The table's scenario for ArduSub SITL: still water at boot (the current is PARAM_SET per cell),
    the default over-ground vehicle, the paper's speeds."""
    path = tmp / f"{name}.toml"
    path.write_text(scenario_toml(size=g.size, obstacles=g.obstacles, start=g.start, current_speed=0.0,
                                  direction_deg=0.0, compensation=True, speed=SPEED,
                                  velocity_semantics="over_ground", map_origin=g.origin)
                    .replace("max_speed = 2.0", f"max_speed = {MAX_SPEED}"))
    return path


def boot(tmp: Path, scen: Path) -> Stack:
    """The stack on ArduSub SITL, GUIDED, armed and holding at the start, back at real time."""
    st = Stack(tmp, scen, sitl="ardusub", ardusub=ardusub_binary(), boot_speedup=BOOT_SPEEDUP)
    st.extra["sim"] = ["--no-current"]  # the current is set per cell (PARAM_SET), not the scenario's
    try:
        st.start_all()
        st.connect()
        st.wait_alive(timeout=90)
        engage_at_start(st, timeout=180)
    except BaseException:
        st.close()
        st.stop_all()
        raise
    return st


#: ArduSub's speed and acceleration limits, logged at the start of a table (docs/paper.md)
LIMIT_PARAMS = ("WPNAV_SPEED", "WPNAV_ACCEL", "PILOT_SPEED_UP", "PILOT_SPEED_DN", "PILOT_ACCEL_Z")


def read_params(st: Stack, names: Sequence[str], timeout: float = 5.0) -> dict[str, float]:
    """The SITL's values of ``names`` (PARAM_REQUEST_READ on SERIAL2); those not answered are left out."""
    link = SitlLink(st)
    got: dict[str, float] = {}
    try:
        for name in names:
            link.conn.mav.send(ml_comp.param_request_read(*link.target, name))
        deadline = time.monotonic() + timeout
        while len(got) < len(names) and time.monotonic() < deadline:
            for ev in link.pump():
                if isinstance(ev, vs.ParamValue) and ev.name in names:
                    got[ev.name] = ev.value
    finally:
        link.close()
    return got


def set_compensation(st: Stack, on: bool) -> None:
    """The controller restarted with (``on``) or without ``--no-compensation``."""
    args = [a for a in st.extra.get("controller", []) if a != "--no-compensation"]
    st.extra["controller"] = args if on else [*args, "--no-compensation"]
    st.stop("controller")
    st.start("controller")
    st.wait_alive()


def failed(reason: str) -> Flight:
    """A cell that was not flown (no plan, no track): F with ``reason``."""
    return Flight(cell=Cell(planned=math.nan, travelled=0.0, reached=False, collided=False,
                            cross_track=math.nan, duration=math.nan, energy=math.nan, failure=reason),
                  plan=[], track=[], collisions=[], current=())


def hold_settled(st: Stack, point: Sequence[float], since: float) -> bool:
    """The navigation since ``since`` [s, bus time] has its last :data:`HOLD_STILL_S` within
    :data:`HOLD_RADIUS` of ``point`` and slower than :data:`HOLD_SPEED` (the first sample at least that
    old)."""
    navs = [n for n in st.rec.snapshot("nav") if n.stamp >= since]
    if not navs or navs[-1].stamp - navs[0].stamp < HOLD_STILL_S:
        return False
    t_from = navs[-1].stamp - HOLD_STILL_S
    return all(math.dist(n.position[:len(point)], point) <= HOLD_RADIUS
               and math.hypot(*n.velocity[:len(point)]) <= HOLD_SPEED
               for n in navs if n.stamp >= t_from)


def fly_cell(st: Stack, g_local: Geometry, g: Geometry, col: Column, row: str, name: str,
             flight_timeout: float, hold_timeout: float) -> tuple[Flight, list[str]]:
    """One cell: the column's current set, back to the start and settled, the flight; in the map frame."""
    if len(g.size) == 3:
        set_current_3d(st, col.speed, col.direction_deg, col.elevation_deg)
    else:
        set_current(st, col.speed, col.direction_deg)
    t_set = time.monotonic()
    notes = hold_at_start(st, g_local, f"{name}-hold", timeout=hold_timeout)
    wait_for(lambda: time.monotonic() >= t_set + SETTLE_S, SETTLE_S + 1.0, "the hold in the new current")
    t_hold = time.time()
    try:
        wait_for(lambda: hold_settled(st, g_local.start, t_hold), hold_timeout, "the hold to settle")
    except AssertionError:
        notes.append(f"hold not settled within {HOLD_RADIUS:g} m after {hold_timeout:g} s")
    notes.append(f"hold settled {time.time() - t_hold:.1f} s after the minimum")
    n_truth = len(st.rec.snapshot("truth"))
    try:
        f = fly(st, g_local, name, ROW_COST[row], timeout=flight_timeout)
    except AssertionError as exc:  # no acceptance or no plan: an F with the reason
        st.check_running()
        f = failed(str(exc))
    truth = st.rec.snapshot("truth")[n_truth:]
    v_top = max((math.hypot(*t.velocity[:2]) for t in truth), default=math.nan)
    w_top = max((math.hypot(*t.water_velocity[:2]) for t in truth if t.water_velocity), default=math.nan)
    notes.append(f"top speed {v_top:.2f} m/s over ground, {w_top:.2f} m/s through the water")
    return to_map(f, g.start), notes


def run_table(n: int, tmp: Path, *, cols: Sequence[int] | None = None, rows: Sequence[str] = ROWS,
              log: Callable[[str], None] = print, flight_timeout: float = FLIGHT_TIMEOUT,
              hold_timeout: float = HOLD_TIMEOUT) -> dict[str, object]:
    """Every selected cell of Table ``n`` (``cols`` 0-based, None: all) on one ArduSub SITL."""
    if n not in TABLES:
        raise ValueError(f"table {n} does not exist; choose 1, 2, 3 or 4")
    header, all_cols = columns(n)
    idx = list(range(len(all_cols))) if cols is None else list(cols)
    g = geometry(n)
    gl = local_geometry(g)
    order = sorted(rows, key=lambda r: not ROW_COMPENSATION[r])  # the compensated rows first
    flights: dict[str, list[Flight | None]] = {r: [None] * len(idx) for r in rows}
    t_boot = time.monotonic()
    st = boot(tmp, scenario(tmp, f"t{n}-ardusub", g))
    try:
        log(f"table {n}: ArduSub SITL engaged after {time.monotonic() - t_boot:.0f} s; "
            + ", ".join(f"{k} {v:g}" for k, v in read_params(st, LIMIT_PARAMS).items()))
        compensation = True
        for row in order:
            if ROW_COMPENSATION[row] != compensation:
                set_compensation(st, ROW_COMPENSATION[row])
                compensation = ROW_COMPENSATION[row]
            for k, ci in enumerate(idx):
                col = all_cols[ci]
                name = f"t{n}-{row}-{ci}".lower()
                t0 = time.monotonic()
                try:
                    f, notes = fly_cell(st, gl, g, col, row, name, flight_timeout, hold_timeout)
                except AssertionError as exc:  # e.g. the current not taken: an F, the table goes on
                    st.check_running()
                    f, notes = failed(str(exc)), []
                flights[row][k] = f
                log(cell_line(n, col, row, f.cell, notes, time.monotonic() - t0))
    finally:
        st.close()
        st.stop_all()
    return {"table": n, "header": header, "columns": [all_cols[i].label for i in idx],
            "currents": [all_cols[i] for i in idx], "flights": flights, "geometry": g, "loop": "ardusub"}
