"""The planner service's decisions, without IO.

:class:`MissionPlanner` takes decoded messages (Goal, MapUpdate, NavState, Origin) with the time
``now`` [s] as an argument and returns what to publish: events and plans. The Zenoh adapter
(``services.planner.service``) only decodes, calls and publishes. It reads no clock: the
optional ``clock`` [s] it is given (the adapter passes ``time.perf_counter``) only times the
planning for ``Plan.planning_ms``.

Frames (docs/ICD.md, "Frames and units"): bus positions are metres in the vehicle's local NED
frame; cell ``(i, j[, k])`` has its centre at ``(i, j[, k]) * cell_size + origin``, with
``origin`` the local position of cell 0 (``PlannerSettings.origin``, or, for a georeferenced map,
``PlannerSettings.origin_geo`` placed by the vehicle's EKF origin from :meth:`handle_origin`).

Goal life cycle (docs/ICD.md): every goal is answered ``goal_accepted`` or ``goal_rejected``,
and every accepted goal ends with exactly one of ``goal_reached``, ``no_path`` or
``goal_cancelled``, all decided and announced here, one message at a time, so no two deciders can
disagree. Arrival: the goal ends (``goal_reached``) when the vehicle's own navigation
(``uuv/{v}/nav``, which only the controller's account may publish) is within ``tolerance`` of the
plan's end -- the controller's own arrival rule -- and not on an event, which any service account
could forge. (The controller used to announce the arrival while the planner ended the goal
silently: a goal the planner saw reached before the controller had engaged the vehicle, then
replaced, ended without any event.) A goal waiting for a first vehicle position that a newer goal
replaces is rejected.

Re-planning for deviation: when the vehicle is farther than ``deviation`` [m] from the plan, the
planner re-plans from where it is, at most once per gap. The gap is ``replan_interval`` (0.5 s)
while re-plans make progress, i.e. each deviation plan is at least ``replan_progress`` (0.5 m)
shorter than the shortest plan so far for the goal; a deviation plan that is not (the vehicle was
pushed back, e.g. by a current it cannot beat) doubles the gap, up to ``replan_backoff_max``
(8 s). A plan that makes progress, a new goal or a map re-plan (never delayed) resets the gap and
the reference length. A vehicle drifting away in a 2.4 m/s current against 2 m/s gets its plans
after 0, ~1, 2, 4, 8, 16, 24 ... s instead of one a second, each longer than the last.

The vehicle's size (docs/planner.md, "The vehicle's size"): the field is built on the map inflated
by ``radius + clearance`` (:mod:`services.planner.inflate`), kept in step with map updates by
re-inflating the neighbourhood of each changed cell; ``occ`` is that configuration-space grid and
``cspace.raw`` the map as received. A goal in an inflated cell is rejected naming the obstacle it
is too near; a vehicle in one plans from the nearest free cell within ``2 + ceil(R)`` cells.

The neural field of the current goal (:class:`services.planner.field.NeuralField`) is kept, so
that re-planning from wherever the vehicle has drifted is a climb of the kept activity
landscape, not a new search.

Planning cost (docs/planner.md, "Current-aware costs"): a goal's ``cost`` (else ``settings.cost``)
``distance``, ``time`` or ``energy``; the latter two plan in the latest valid CurrentEstimate (uniform,
zero before the first) with the goal's speed as the speed through the water, and each Plan says the cost
and the current it assumed. Re-planning for the current (:meth:`MissionPlanner.handle_current`): when the
estimate has moved more than ``current_threshold`` from the one last checked, at most once per
``current_interval``; the new plan is adopted only if it is cheaper, under the new estimate, than the
current plan's path by more than ``current_gain`` (a fraction) -- so two near-equal plans never flip.

A current field (:meth:`MissionPlanner.handle_field`, message CurrentField; docs/planner.md, "A current
field"): resampled onto the map's cells, it replaces the uniform estimate for time / energy goals while it
is valid (until its ``valid_until``); one that does not match the map's dimension or does not cover the map
is refused with one event and changes nothing. A new field, or its expiry, is reconsidered by the same rules
(the largest change over the cells against ``current_threshold``, ``current_interval``, ``current_gain``);
a reconsideration the interval holds back is made by :meth:`MissionPlanner.tick` once it has passed. With
``field_bias`` the field is shifted by the uniform difference between the latest valid estimate and the
field at the vehicle's cell (a forecast's bias); a change of that bias is reconsidered like a change of the
estimate.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from protocol.frames import map_origin_local
from protocol.messages import (
    ARRIVAL_TOLERANCE,
    Cancel,
    CurrentEstimate,
    CurrentField,
    Goal,
    MapUpdate,
    NavState,
    Notice,
    Origin,
    Plan,
)
from services.geometry import polyline_distance, remaining_length
from services.planner.costs import cost_model, field_on_grid, path_cost
from services.planner.field import BufferPool, NeuralField
from services.planner.inflate import Inflation, radius_cells
from services.planner.kernels import DEFAULT_COMPILE_ABOVE
from services.planner.result import PlanningError, PlanResult
from services.planner.smooth import smooth_path

_goal_ids = itertools.count(1)


@dataclass(frozen=True, slots=True, kw_only=True)
class PlannerSettings:
    cell_size: float = 1.0  # [m]
    speed: float = 1.0  # default desired speed over ground |v_d| [m/s]
    max_speed: float = 2.0  # fastest goal speed accepted [m/s]
    smooth: bool = False  # any-angle line-of-sight shortcuts
    deviation: float = 1.0  # [m] re-plan when the vehicle is farther than this from the plan
    replan_interval: float = 0.5  # [s] at most one deviation re-plan per interval (the base gap)
    #: [s] the longest gap between deviation re-plans that make no progress (the back-off's cap)
    replan_backoff_max: float = 8.0
    #: [m] a deviation re-plan makes progress when its path is this much shorter than the
    #: shortest plan so far for the goal
    replan_progress: float = 0.5
    nav_timeout: float = 5.0  # [s] a vehicle position older than this is not used
    nav_wait: float = 10.0  # [s] a goal waits this long for a first vehicle position
    #: [m] the goal is reached within this distance of the plan's end: the controller's arrival
    #: radius (services.controller.core.ControllerSettings.tolerance, ``--tolerance``)
    tolerance: float = ARRIVAL_TOLERANCE
    origin: tuple[float, ...] | None = None  # [m] local NED position of cell 0 (None: all 0)
    #: (lat, lon[, depth]) [deg, deg, m] of cell 0 for a georeferenced map (then ``origin`` is
    #: unused and the vehicle's EKF origin, message Origin, places the map)
    origin_geo: tuple[float, ...] | None = None
    cost: str = "distance"  # the planning cost of a goal without one (costs.COST_KINDS)
    #: [m/s] a time / energy plan is reconsidered when the estimate moves farther than this from the
    #: current last checked
    current_threshold: float = 0.1
    current_interval: float = 5.0  # [s] at most one reconsideration for the current per interval
    #: a reconsidered plan replaces the current one only when it is cheaper by more than this fraction
    current_gain: float = 0.02
    #: [m] the hull's radius (``[vehicle] radius``) and the margin kept beyond it (``[planner]
    #: clearance``): the field plans on the map inflated by their sum (0: the point vehicle)
    radius: float = 0.0
    clearance: float = 0.0
    #: [cells] a larger map runs the field's compiled kernels, a smaller one the plain ones
    #: (services/planner/kernels.py; ``[planner] compile_above``)
    compile_above: int = DEFAULT_COMPILE_ABOVE
    #: correct a CurrentField by the uniform difference between the estimate and the field at the vehicle
    field_bias: bool = False


@dataclass(frozen=True, slots=True)
class _Field:
    """A CurrentField in force, resampled onto the map's cells (``values``: grid + (ndim,) [m/s])."""

    id: str
    stamp: float
    source: str
    valid_until: float | None
    values: np.ndarray

    @property
    def key(self) -> FieldKey:
        """What tells two fields apart: a field re-sent under its id with a new stamp is a new one."""
        return (self.id, self.stamp)


FieldKey = tuple[str, float]  # a CurrentField's (id, stamp)
Assumed = tuple[float, ...] | np.ndarray  # a uniform current (ndim,) or a field grid + (ndim,) [m/s]


@dataclass(slots=True)
class _Active:
    goal: Goal
    goal_id: str
    cell: tuple[int, ...]
    field: NeuralField
    plan: Plan | None = None
    seq: int = -1
    last_replan: float = -math.inf
    #: [s] the gap the next deviation re-plan waits for (``replan_interval``, doubled by each
    #: deviation re-plan without progress up to ``replan_backoff_max``)
    backoff: float = 0.0
    best_length: float = math.inf  # [m] the shortest plan for this goal since the last reset
    cost: str = "distance"
    assumed: Assumed | None = None  # [m/s] the current the field was solved in (time / energy)
    field_id: str | None = None  # the CurrentField ``assumed`` is (None: the uniform estimate)
    checked: Assumed | None = None  # [m/s] the current (estimate or field) last reconsidered against
    checked_field: FieldKey | None = None  # the CurrentField last reconsidered against (None: the estimate)
    checked_bias: tuple[float, ...] | None = None  # [m/s] the field's bias correction last checked
    last_current: float = -math.inf  # [s] when the plan was last reconsidered for the current
    total: float = math.nan  # the plan's cost when published (time [s], energy, or length [cells])
    route: np.ndarray | None = None  # ``route_of``'s waypoints as an array (every NavState measures it)
    route_of: Plan | None = None

    def waypoints(self) -> np.ndarray:
        """The plan's waypoints as an (n, ndim) array, made once per plan."""
        assert self.plan is not None
        if self.route_of is not self.plan or self.route is None:
            self.route, self.route_of = np.asarray(self.plan.waypoints, dtype=np.float64), self.plan
        return self.route


class MissionPlanner:
    """Goal validation, planning, re-planning and map updates for one vehicle."""

    def __init__(self, occupancy: np.ndarray, settings: PlannerSettings, *, vehicle: str = "uuv1",
                 clock: Callable[[], float] | None = None) -> None:
        occ = np.asarray(occupancy).astype(bool, copy=True)
        if occ.ndim not in (2, 3) or occ.size == 0:
            raise ValueError("the planner needs a non-empty 2D or 3D occupancy grid")
        for name, v, dims in (("origin", settings.origin, (occ.ndim,)),
                              ("origin_geo", settings.origin_geo, (2, 3) if occ.ndim == 3 else (2,))):
            if v is not None and (len(v) not in dims or not all(math.isfinite(x) for x in v)):
                raise ValueError(f"{name} needs {' or '.join(map(str, dims))} finite numbers, got {v!r}")
        if settings.origin is not None and settings.origin_geo is not None:
            raise ValueError("give origin (local metres) or origin_geo (degrees), not both")
        #: the map as received and its configuration space; ``occ`` is the latter (the field's map)
        self.cspace = Inflation(occ, radius_cells(settings.radius, settings.clearance, settings.cell_size))
        self.occ = self.cspace.grid
        self.s = settings
        self.vehicle = vehicle
        self._clock = clock
        self._pool = BufferPool()  # solver buffers reused by the next goal's field
        self.active: _Active | None = None
        self.nav: NavState | None = None
        self.pending: tuple[Goal, float] | None = None  # a goal waiting for a vehicle position
        #: [m] local NED position of cell 0; None while a georeferenced map waits for the Origin
        self.origin: tuple[float, ...] | None = (
            None if settings.origin_geo is not None
            else tuple(float(x) for x in (settings.origin or (0.0,) * occ.ndim)))
        self.ekf_origin: Origin | None = None
        #: [m/s] the latest valid current estimate (map axes, ndim components); None before the first
        self.current: tuple[float, ...] | None = None
        #: the latest valid CurrentField, resampled onto the map (None: none, or it expired)
        self.cfield: _Field | None = None
        #: the field + its bias, cached by (field key, bias)
        self._biased: tuple[tuple[FieldKey, tuple[float, ...]], np.ndarray] | None = None
        self.stats = {"goals": 0, "rejected": 0, "plans": 0, "map_updates": 0, "reached": 0}

    # ----------------------------------------------------------------- geometry
    @property
    def ndim(self) -> int:
        return int(self.occ.ndim)

    def _o(self) -> tuple[float, ...]:
        assert self.origin is not None, "no map origin yet"
        return self.origin

    def to_cell(self, position: tuple[float, ...]) -> tuple[int, ...]:
        """The cell whose centre is nearest to local ``position`` [m]."""
        return tuple(int(math.floor((p - o) / self.s.cell_size + 0.5))
                     for p, o in zip(position, self._o(), strict=True))

    def to_local(self, cell: tuple[float, ...] | np.ndarray) -> tuple[float, ...]:
        """The local position [m] of a cell centre (or of fractional cell coordinates)."""
        return tuple(float(c) * self.s.cell_size + o for c, o in zip(cell, self._o(), strict=True))

    def _in_cells(self, points: object) -> np.ndarray:
        """Local positions [m] as (fractional) cell coordinates."""
        return (np.asarray(points, dtype=float) - np.asarray(self._o())) / self.s.cell_size

    def inside(self, cell: tuple[int, ...]) -> bool:
        return all(0 <= c < n for c, n in zip(cell, self.occ.shape, strict=True))

    def _extent(self) -> str:
        """The map's cell centres in the local frame [m], axis by axis."""
        lo = self.to_local((0,) * self.ndim)
        hi = self.to_local(tuple(n - 1 for n in self.occ.shape))
        return " x ".join(f"[{a:g}, {b:g}]" for a, b in zip(lo, hi, strict=True))

    def _no_origin(self) -> str | None:
        if self.origin is not None:
            return None
        return (f"the map is georeferenced (cell 0 at {_fmt(self.s.origin_geo or ())}) and the "
                f"vehicle's EKF origin (uuv/{self.vehicle}/origin) has not arrived yet; wait "
                "until the controller publishes it, then resend")

    def _timed(self, fn: Callable[[], PlanResult]) -> tuple[PlanResult, float]:
        """Run a planning query; its duration [ms] by the injected clock (0 without one)."""
        if self._clock is None:
            return fn(), 0.0
        t0 = self._clock()
        res = fn()
        return res, (self._clock() - t0) * 1e3

    def _vehicle_position(self, now: float) -> tuple[float, ...] | None:
        nav = self.nav
        if nav is None or now - nav.stamp > self.s.nav_timeout:
            return None
        return nav.position[: self.ndim] if len(nav.position) >= self.ndim else None

    def _start_cell(self, position: tuple[float, ...]) -> tuple[int, ...] | None:
        """The vehicle's cell, or the nearest free cell around it (radius <= 2) when it
        sits in an obstacle cell or just outside the map."""
        c0 = self.to_cell(position)
        if self.inside(c0) and not self.occ[c0]:
            return c0
        best: tuple[float, tuple[int, ...]] | None = None
        reach = 2 + math.ceil(self.cspace.r)  # out of the inflated band around an obstacle
        for off in itertools.product(range(-reach, reach + 1), repeat=self.ndim):
            c = tuple(a + b for a, b in zip(c0, off, strict=True))
            if self.inside(c) and not self.occ[c]:
                d = math.dist(self.to_local(c), position)
                if best is None or d < best[0]:
                    best = (d, c)
        return None if best is None else best[1]

    # ----------------------------------------------------------------- goals
    def handle_goal(self, goal: Goal, now: float) -> list[Notice | Plan]:
        """Validate and adopt a new goal; on any problem the previous goal stays in force."""
        self.stats["goals"] += 1
        gid = goal.id or f"g{next(_goal_ids)}-{int(now * 1000) % 100000000}"
        problem = self._goal_problem(goal)
        if problem:
            return self._reject(gid, problem)
        cell = self.to_cell(goal.position)
        pos = self._vehicle_position(now)
        outs: list[Notice | Plan] = []
        if self.pending is not None and self.pending[0].id != gid:  # answered, never silently dropped
            outs += self._reject(str(self.pending[0].id), f"replaced by goal {gid} while waiting for a "
                                 "vehicle position (uuv/{v}/nav) to plan from")
        if pos is None:
            # plan as soon as the vehicle's position arrives (start order must not matter)
            self.pending = (replace(goal, id=gid), now + self.s.nav_wait)
            return outs
        self.pending = None
        start = self._start_cell(pos)
        if start is None:
            return outs + self._reject(gid, f"the vehicle at {_fmt(pos)} m is not in or next to a "
                                       "free cell of the map; move it into free water first")
        cost = goal.cost or self.s.cost
        speed = goal.speed if goal.speed is not None else self.s.speed
        fkey, bias = self._field_state(now)
        assumed = self._materialize(fkey, bias) if cost != "distance" else None
        fkey = fkey if cost != "distance" else None
        fld = self._field(cell, cost, speed, assumed)
        res, ms = self._timed(lambda: fld.path_from(start))
        if not res.reached:
            self.stats["rejected"] += 1
            msg = (f"position {_fmt(goal.position)}: no collision-free path from the vehicle's cell "
                   f"{list(start)} to cell {list(cell)}; choose a goal in the same free region")
            return [*outs, Notice(kind="no_path", level="warning", message=msg, goal_id=gid),
                    Notice(kind="goal_rejected", level="warning", message=msg, goal_id=gid,
                        data={"field": "position"})]
        goal = replace(goal, id=gid, speed=goal.speed if goal.speed is not None else self.s.speed)
        old = self.active
        self.active = _Active(goal=goal, goal_id=gid, cell=cell, field=fld, cost=cost, assumed=assumed,
                              field_id=fkey[0] if fkey else None, checked=assumed, checked_field=fkey,
                              checked_bias=bias)
        if old is not None:  # its acceptance ends here (also when the same id is sent again)
            outs.append(Notice(kind="goal_cancelled", message=f"goal {old.goal_id} replaced by {gid}",
                            goal_id=old.goal_id))
        outs.append(Notice(kind="goal_accepted", goal_id=gid,
                        message=f"goal {gid} at {_fmt(goal.position)} m accepted (cell {list(cell)})",
                        data={"position": list(goal.position), "speed": goal.speed}))
        outs += self._publish_plan(res.path, ms, now, "goal", pos, res.total)
        return outs

    def _current_now(self) -> tuple[float, ...]:
        return self.current if self.current is not None else (0.0,) * self.ndim

    def _field_state(self, now: float) -> tuple[FieldKey | None, tuple[float, ...] | None]:
        """The valid field's key (None: none, plan in the estimate) and its bias correction [m/s] (None: not
        corrected -- ``field_bias`` off, or no valid estimate or vehicle position yet)."""
        f = self.cfield
        if f is None or (f.valid_until is not None and now > f.valid_until):
            return None, None
        if not self.s.field_bias or self.current is None:
            return f.key, None
        pos = self._vehicle_position(now)
        if pos is None:
            return f.key, None
        cell = tuple(min(max(c, 0), n - 1) for c, n in zip(self.to_cell(pos), self.occ.shape, strict=True))
        return f.key, tuple(float(e - x) for e, x in zip(self.current, f.values[cell], strict=True))

    def _materialize(self, fkey: FieldKey | None, bias: tuple[float, ...] | None) -> Assumed:
        """The current of :meth:`_field_state`'s answer: the estimate, the field, or the field + its bias
        (cached, so that the same answer is the same array)."""
        if fkey is None or self.cfield is None:
            return self._current_now()
        if bias is None:
            return self.cfield.values
        key = (fkey, bias)
        if self._biased is None or self._biased[0] != key:
            arr = self.cfield.values + np.asarray(bias)
            arr.setflags(write=False)
            self._biased = (key, arr)
        return self._biased[1]

    def _field(self, cell: tuple[int, ...], cost: str, speed: float,
               current: Assumed | None) -> NeuralField:
        if cost == "distance":
            return NeuralField(self.occ, cell, pool=self._pool, compile_above=self.s.compile_above)
        return NeuralField(self.occ, cell, pool=self._pool, cost=cost, speed=speed, current=current,
                           cell_size=self.s.cell_size, compile_above=self.s.compile_above)

    def handle_current(self, est: CurrentEstimate, now: float) -> list[Notice | Plan]:
        """Keep the latest valid estimate; reconsider a time / energy plan when it has changed (module
        docstring, "Planning cost")."""
        if not est.valid:
            return []
        v = tuple(float(x) for x in est.velocity[: self.ndim])
        self.current = v + (0.0,) * (self.ndim - len(v))
        return self._reconsider(now)

    def handle_field(self, msg: CurrentField, now: float) -> list[Notice | Plan]:
        """Adopt a CurrentField for time / energy goals (resampled onto the map), or refuse it with one
        ``current_field`` warning and change nothing (module docstring, "A current field")."""
        old = self.cfield
        if old is not None and old.id == msg.id and old.stamp == msg.stamp:
            return []  # the same field re-sent: already in force
        data = {"id": msg.id, "source": msg.source}
        problem = self._no_origin()
        if problem is None and msg.valid_until is not None and msg.valid_until < now:
            problem = f"it expired at {msg.valid_until:.3f} (valid_until), {now - msg.valid_until:.1f} s ago"
        values = None
        if problem is None:
            try:
                values = field_on_grid(msg.values(), msg.origin, msg.spacing,
                                       tuple(int(n) for n in self.occ.shape), self._o(), self.s.cell_size)
            except PlanningError as exc:
                problem = str(exc)
        if problem is not None or values is None:
            return [Notice(kind="current_field", level="warning",
                           message=f"current field {msg.id} refused: {problem}; the planner keeps "
                                   + (f"field {old.id}" if old is not None else "the current estimate"),
                           data={**data, "accepted": False})]
        values.setflags(write=False)
        self.cfield = _Field(id=msg.id, stamp=msg.stamp, source=msg.source, valid_until=msg.valid_until,
                             values=values)
        top = float(np.sqrt((values * values).sum(axis=-1)).max())
        until = "" if msg.valid_until is None else f", valid until {msg.valid_until:.3f}"
        outs: list[Notice | Plan] = [Notice(
            kind="current_field",
            message=f"current field {msg.id} ({msg.source}, {' x '.join(map(str, msg.shape))} nodes) in "
                    f"force for time / energy goals: up to {top:.3f} m/s over the map{until}",
            data={**data, "accepted": True, "max_speed": round(top, 4), "shape": list(msg.shape),
                  "valid_until": msg.valid_until})]
        return outs + self._reconsider(now)

    def _reconsider(self, now: float) -> list[Notice | Plan]:
        """Re-plan a time / energy goal in the current of now (field or estimate) when it differs from the
        one last checked by more than ``current_threshold`` somewhere on the map, at most once per
        ``current_interval``; adopt the new plan only if it beats the kept path's cost in that current by
        more than ``current_gain``."""
        a = self.active
        if a is None or a.plan is None or a.cost == "distance" or a.checked is None:
            return []
        if now - a.last_current < self.s.current_interval:
            return []  # too soon: a changed estimate comes again, a changed field is taken up by tick()
        fkey, bias = self._field_state(now)
        if fkey is not None and fkey == a.checked_field:  # the same field: only its bias can have moved
            zero = (0.0,) * self.ndim
            if math.dist(bias or zero, a.checked_bias or zero) <= self.s.current_threshold:
                return []
            cur = self._materialize(fkey, bias)
        else:
            cur = self._materialize(fkey, bias)
            if cur is a.checked:
                return []
            if _largest_change(cur, a.checked) <= self.s.current_threshold:
                a.checked_field = fkey  # near-equal: nothing to re-plan (e.g. a field re-sent under a new id)
                a.checked_bias = bias
                return []
        pos = self._vehicle_position(now)
        start = self._start_cell(pos) if pos is not None else None
        if pos is None or start is None:
            return []
        a.last_current, a.checked, a.checked_field, a.checked_bias = now, cur, fkey, bias
        speed = a.goal.speed if a.goal.speed is not None else self.s.speed
        fld = self._field(a.cell, a.cost, speed, cur)
        res, ms = self._timed(lambda: fld.path_from(start))
        if not res.reached:
            return []  # the kept plan stays; the vehicle's own re-plans report a lost path
        old = a.field.path_from(start)
        model = cost_model(a.cost, tuple(int(n) for n in self.occ.shape), speed=speed, current=cur,
                           cell_size=self.s.cell_size)
        old_cost = path_cost(model, old.path) if old.reached else math.inf
        if not res.total < (1.0 - self.s.current_gain) * old_cost:
            return []
        a.field, a.assumed, a.field_id = fld, cur, (fkey[0] if fkey else None)
        return self._publish_plan(res.path, ms, now, "current", pos, res.total)

    def _goal_problem(self, goal: Goal) -> str | None:
        no_origin = self._no_origin()
        if no_origin:
            return no_origin
        if len(goal.position) != self.ndim:
            return (f"field 'position': the map is {self.ndim}D, so give {self.ndim} coordinates "
                    f"[m], got {len(goal.position)}")
        if goal.speed is not None and goal.speed > self.s.max_speed:
            return (f"field 'speed': {goal.speed:g} m/s exceeds the vehicle's {self.s.max_speed:g} m/s; "
                    "send a lower speed or omit it")
        cell = self.to_cell(goal.position)
        if not self.inside(cell):
            return (f"field 'position': {_fmt(goal.position)} m is outside the map {self._extent()} m; "
                    "send a position inside it")
        if self.cspace.raw[cell]:
            return (f"field 'position': {_fmt(goal.position)} m lies in obstacle cell {list(cell)}; "
                    "send a position in free water")
        if self.occ[cell]:
            near = self.cspace.why_blocked(cell)
            what = (f"obstacle cell {list(near)}" if near is not None and self.inside(near)
                    else "the map's edge")
            return (f"field 'position': {_fmt(goal.position)} m is closer to {what} than the vehicle's "
                    f"radius + clearance ({self.s.radius + self.s.clearance:g} m); send a position "
                    "farther from it")
        return None

    def _reject(self, gid: str, message: str) -> list[Notice | Plan]:
        self.stats["rejected"] += 1
        fld = message.split("'")[1] if message.startswith("field '") else None
        return [Notice(kind="goal_rejected", level="warning", message=message, goal_id=gid,
                    data={"field": fld} if fld else {})]

    def handle_cancel(self, msg: Cancel, now: float) -> list[Notice | Plan]:
        """An operator's Cancel: end the current goal (``goal_cancelled`` and a stop plan), or say
        why nothing was cancelled."""
        a = self.active
        if a is None:
            return [Notice(kind="warning", level="warning", goal_id=msg.goal_id,
                           message="cancel ignored: there is no goal to cancel")]
        if msg.goal_id is not None and msg.goal_id != a.goal_id:
            return [Notice(kind="warning", level="warning", goal_id=msg.goal_id,
                           message=f"cancel of goal {msg.goal_id} ignored: the current goal is {a.goal_id}")]
        return self.cancel(f"by the operator{': ' + msg.reason if msg.reason else ''}", now)

    def cancel(self, reason: str, now: float) -> list[Notice | Plan]:
        """Drop the current goal: a ``goal_cancelled`` event and a stop plan."""
        a = self.active
        if a is None:
            return []
        self.active = None
        return [Notice(kind="goal_cancelled", message=f"goal {a.goal_id} cancelled: {reason}",
                       goal_id=a.goal_id), *self._stop_plan(a, now)]

    def _stop_plan(self, a: _Active, now: float) -> list[Notice | Plan]:
        """The plan that tells the controller to stop following and hold: one waypoint, where
        the vehicle is (``reason = "stop"``). Plans are the only orders the controller takes."""
        if a.plan is None:
            return []
        pos = self._vehicle_position(now)
        hold = tuple(float(x) for x in pos) if pos is not None else a.plan.waypoints[0]
        a.seq += 1
        return [Plan(stamp=now, goal_id=a.goal_id, waypoints=(hold,), length=0.0, method=a.plan.method,
                     speed=a.plan.speed, seq=a.seq, reason="stop", heading=a.goal.heading)]

    def _arrived(self, pos: tuple[float, ...]) -> bool:
        """The vehicle is within ``tolerance`` of the current plan's end (the controller's rule)."""
        a = self.active
        return (a is not None and a.plan is not None
                and math.dist(pos, a.plan.waypoints[-1]) <= self.s.tolerance)

    def handle_origin(self, origin: Origin, now: float) -> list[Notice | Plan]:
        """The vehicle's EKF origin: place a georeferenced map in the local frame. If it moves
        while a goal is active, that goal is cancelled (its cell would no longer be where the
        operator meant); a goal still waiting for a vehicle position is checked again when it
        arrives."""
        geo = self.s.origin_geo
        if geo is None:
            return []
        new = map_origin_local(geo, self.ndim, origin.latitude, origin.longitude, origin.altitude)
        old = self.origin
        self.ekf_origin = origin
        self.origin = new
        if old is None or math.dist(old, new) <= 1e-3:
            if old is None:
                return [Notice(kind="map_updated", message=f"map placed by the vehicle's EKF origin: "
                                                           f"cell 0 at {_fmt(new)} m",
                               data={"origin": list(new)})]
            return []
        outs = self.cancel("the vehicle's EKF origin moved; the map moved with it, resend the goal", now)
        return [*outs, Notice(kind="map_updated", level="warning",
                              message=f"the vehicle's EKF origin moved: map cell 0 now at {_fmt(new)} m",
                              data={"origin": list(new)})]

    # ----------------------------------------------------------------- plans
    def _publish_plan(self, path: np.ndarray, ms: float, now: float, reason: str,
                      pos: tuple[float, ...], total: float) -> list[Notice | Plan]:
        a = self.active
        assert a is not None
        cells = np.asarray(path, dtype=float)
        if self.s.smooth and len(cells) > 2:
            cells = np.asarray(smooth_path(self.occ, np.asarray(path)), dtype=float)
        wps = [self.to_local(c) for c in cells]
        # Start from where the vehicle actually is. Safe: the vehicle lies in the first cell,
        # so the segment to the second waypoint stays inside the (free) box of the first move.
        start = tuple(float(x) for x in pos[: self.ndim])
        if len(wps) >= 2:
            wps[0] = start
        else:
            wps = [start, wps[0]]
        length = sum(math.dist(p, q) for p, q in zip(wps, wps[1:], strict=False))  # [m]
        a.seq += 1
        speed = a.goal.speed if a.goal.speed is not None else self.s.speed
        assumed = a.assumed
        if isinstance(assumed, np.ndarray):  # a field: its value at the plan's first cell
            first = tuple(int(x) for x in np.asarray(path)[0])
            assumed = tuple(float(x) for x in assumed[first])
        a.plan = Plan(stamp=now, goal_id=a.goal_id, waypoints=tuple(wps), length=length,
                      method="field+smooth" if self.s.smooth else "field", speed=speed, seq=a.seq,
                      reason=reason, planning_ms=ms, heading=a.goal.heading, cost=a.cost,
                      current=assumed, current_field=a.field_id)
        a.total = total
        a.last_replan = now
        self._pace(a, reason, length)
        self.stats["plans"] += 1
        return [a.plan, Notice(kind="plan_ready", goal_id=a.goal_id,
                            message=f"plan {a.seq} for goal {a.goal_id}: {len(wps)} waypoints, "
                                    f"{a.plan.length:.3f} m ({reason})",
                            data={"seq": a.seq, "length": a.plan.length, "reason": reason,
                                  "waypoints": len(wps), "planning_ms": ms})]

    def _pace(self, a: _Active, reason: str, length: float) -> None:
        """The deviation re-plan back-off after a plan of ``length`` [m] (module docstring,
        "Re-planning for deviation"): a goal or map plan sets the reference and the base gap; a
        deviation plan no shorter than the reference by ``replan_progress`` doubles the gap."""
        base = self.s.replan_interval
        if reason == "deviation" and not length < a.best_length - self.s.replan_progress:
            a.backoff = min(max(2.0 * a.backoff, base), max(self.s.replan_backoff_max, base))
            return
        a.backoff = base
        a.best_length = length if reason != "deviation" else min(a.best_length, length)

    def _replan(self, now: float, reason: str) -> list[Notice | Plan]:
        a = self.active
        pos = self._vehicle_position(now)
        if a is None or pos is None:
            return []
        start = self._start_cell(pos)
        res, ms = self._timed(lambda: a.field.path_from(start)) if start is not None else (None, 0.0)
        if res is None or not res.reached:
            gid = a.goal_id
            self.active = None
            return [*self._stop_plan(a, now),
                    Notice(kind="no_path", level="warning", goal_id=gid,
                           message=f"goal {gid}: no collision-free path left from {_fmt(pos)} m "
                                   f"({reason}); the goal is dropped, send a new one")]
        return self._publish_plan(res.path, ms, now, reason, pos, res.total)

    def tick(self, now: float) -> list[Notice | Plan]:
        """Periodic work: give up on a goal that waited too long for a vehicle position; drop an expired
        current field; reconsider a plan for a field the interval held back."""
        outs: list[Notice | Plan] = []
        f = self.cfield
        if f is not None and f.valid_until is not None and now > f.valid_until:
            self.cfield = None
            outs.append(Notice(kind="current_field", level="warning",
                               message=f"current field {f.id} expired (valid_until {f.valid_until:.3f}); "
                                       "time / energy goals are planned in the current estimate again",
                               data={"id": f.id, "source": f.source, "accepted": False, "expired": True}))
        a = self.active
        if a is not None and a.cost != "distance" and a.checked is not None \
                and a.checked_field != (self.cfield.key if self.cfield is not None else None):
            outs += self._reconsider(now)
        return outs + self._tick_pending(now)

    def _tick_pending(self, now: float) -> list[Notice | Plan]:
        if self.pending is not None and now > self.pending[1]:
            goal, _ = self.pending
            self.pending = None
            assert goal.id is not None
            return self._reject(goal.id, f"no vehicle position (uuv/{{v}}/nav) within "
                                f"{self.s.nav_wait:g} s to plan from; start the controller and the "
                                "vehicle link, then resend the goal")
        return []

    def handle_nav(self, nav: NavState, now: float) -> list[Notice | Plan]:
        """Keep the vehicle position; re-plan from it when it has left the plan."""
        self.nav = nav
        if self._vehicle_position(now) is None:  # too old, or fewer coordinates than the map
            return []
        if self.pending is not None:
            goal, _ = self.pending
            self.stats["goals"] -= 1  # counted when it arrived
            return self.handle_goal(goal, now)
        a = self.active
        if a is None or a.plan is None:
            return []
        pos = nav.position[: self.ndim]
        if self._arrived(pos):  # the goal is done: announce it and stop planning for it
            self.active = None
            self.stats["reached"] += 1
            d = math.dist(pos, a.plan.waypoints[-1])
            return [Notice(kind="goal_reached", goal_id=a.goal_id,
                           message=f"goal {a.goal_id} reached: {d:.2f} m from it",
                           data={"position": [float(x) for x in pos], "distance": round(d, 4)})]
        if now - a.last_replan < a.backoff:
            return []
        if polyline_distance(pos, a.waypoints()) > self.s.deviation:
            return self._replan(now, "deviation")
        return []

    def current_plan(self) -> Plan | None:
        return None if self.active is None else self.active.plan

    # ----------------------------------------------------------------- map updates
    def handle_map(self, update: MapUpdate, now: float) -> list[Notice | Plan]:
        """Apply obstacle changes; re-plan when the current plan is affected."""
        no_origin = self._no_origin()
        if no_origin:
            return [Notice(kind="map_rejected", level="warning", message=no_origin)]
        changes: dict[tuple[int, ...], bool] = {}
        for blocked, pts in ((True, update.add), (False, update.remove)):
            for p in pts:
                if len(p) != self.ndim:
                    return [Notice(kind="map_rejected", level="warning",
                                message=f"field '{'add' if blocked else 'remove'}': the map is "
                                        f"{self.ndim}D, positions need {self.ndim} coordinates "
                                        "[m]; send e.g. " + _fmt((1.0,) * self.ndim))]
                c = self.to_cell(p)
                if not self.inside(c):
                    return [Notice(kind="map_rejected", level="warning",
                                message=f"field '{'add' if blocked else 'remove'}': {_fmt(p)} m is "
                                        f"outside the map {self._extent()} m; send positions "
                                        "inside it")]
                changes[c] = blocked
        a = self.active
        changed = sum(bool(self.cspace.raw[c]) != b for c, b in changes.items())
        changes = self._apply(changes)  # from here on: the configuration space's changes
        if a is not None and changes.get(a.cell) is True:  # one ending: no_path, and a stop plan
            self.active = None
            what = "an obstacle" if self.cspace.raw[a.cell] else "too near an obstacle for the vehicle's size"
            return [*self._stop_plan(a, now),
                    Notice(kind="no_path", level="warning", goal_id=a.goal_id,
                           message=f"goal {a.goal_id}: the goal cell became {what}; the goal is "
                                   "dropped, send a new one")]
        self.stats["map_updates"] += 1
        outs: list[Notice | Plan] = [
            Notice(kind="map_updated", message=f"map update: {changed} cell(s) changed",
                   data={"changed": changed, "id": update.id})]
        if a is None or a.plan is None or not changes:
            return outs
        pos = self._vehicle_position(now)
        if pos is None:
            return outs
        affected = self._plan_affected(a, changes, pos)
        if affected:
            outs += self._replan(now, "map")
        return outs

    def _apply(self, changes: dict[tuple[int, ...], bool]) -> dict[tuple[int, ...], bool]:
        """Apply the map's ``changes``; the configuration-space cells that changed (the field's)."""
        cells, blocked = self.cspace.update(changes)
        if cells and self.active is not None:
            self.active.field.update(cells, blocked)
        return dict(zip(cells, blocked, strict=True))

    def _plan_affected(self, a: _Active, changes: dict[tuple[int, ...], bool],
                       pos: tuple[float, ...]) -> bool:
        assert a.plan is not None
        wps = self._in_cells(a.plan.waypoints)
        added = [c for c, b in changes.items() if b]
        for c in added:
            if polyline_distance(np.asarray(c, dtype=float), wps) <= 1.0:
                return True
        if any(not b for b in changes.values()):
            start = self._start_cell(pos)
            if start is not None:
                d = a.field.distance(start)
                rest = remaining_length(self._in_cells(pos), wps)
                if a.cost != "distance":  # the plan's cost, pro rata of its remaining length (estimate)
                    rest = a.total * rest / max(a.plan.length / self.s.cell_size, 1e-9)
                if d < rest - 1e-6:
                    return True
        return False


# --------------------------------------------------------------------------- geometry helpers
def _largest_change(a: Assumed, b: Assumed) -> float:
    """The largest |a - b| [m/s] over the map's cells (a uniform current broadcasts against a field)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    return float(np.sqrt((d * d).sum(axis=-1)).max())


def _fmt(p: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{x:g}" for x in p) + "]"
