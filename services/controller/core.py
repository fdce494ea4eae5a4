"""The controller's decisions, without IO: which velocity to send the vehicle, and when.

Inputs (each with ``now`` [s]): the latest Plan, CurrentEstimate, the estimator's presence,
and on every control tick the vehicle's state and link health. Output of a tick: the
through-water velocity to command (or None: send nothing), the Setpoint record of it and
any events. The adapter (``services.controller.service``) does the MAVLink and Zenoh IO.

Per tick (paper Sec. II-C): v_d from the path follower (``guidance``), v_cur from the
latest estimate, v_plan = v_d - v_cur (``compensation``, eqs. 4-5); with compensation off
the paper's BNNP baseline sends v_d.

Degraded inputs:
* estimate older than ``current_stale`` [s] or estimator gone: ``warning`` event, keep the
  last estimate up to ``current_hold`` [s], then a ``failsafe`` event and the vehicle holds where
  it is (the current is unknown: v_cur = 0 is not compensated for) until estimates return;
* an uncertain estimate: the plan's v_d is scaled by ``max(0, 1 - k sigma / v)`` (sigma the
  estimate's 1-sigma magnitude grown by ``sigma_growth`` per second of age, v the plan's speed);
* what is sent depends on the vehicle's velocity semantics (``over_ground``: the feasible
  over-ground velocity ``s v_d``; ``water_relative``: v_plan) and, when no positive speed along
  the path is reachable, on ``infeasible`` (hold / continue / abort; docs/ICD.md);
* ``setpoint = "position_velocity"`` (over-ground vehicles): the tick's result also carries a
  position target, the path follower's progress point (2D plans at ``depth``, or the depth latched
  when sending began), which the adapter sends with the velocity as its feed-forward; velocity only while an
  infeasible current's action is being sent (docs/ICD.md, "MAVLink");
* the autopilot's navigation degraded (its EKF_STATUS_REPORT, ``tick(ekf=...)``): the velocity is
  scaled by :mod:`services.controller.navquality`'s speed law, zero (a velocity-only hold, the goal
  kept) while the EKF's horizontal position is not usable; never a mode change or a disarm;
* planner gone: nothing special, the current plan is finished, then the vehicle holds;
* vehicle link lost (no HEARTBEAT for ``link_timeout`` [s], default 3): ``failsafe`` event,
  nothing is sent; when the link returns the controller flies on only if the vehicle is still
  GUIDED and armed (else it is an override);
* no plan, or the goal reached: hold the last position (station keeping against the current).

Who commands the vehicle (docs/faults.md, "Who commands the vehicle"): the controller asks for
GUIDED and arming only on an operator's action, a new goal or a Resume (:class:`Authority`).
Once it has the vehicle, anyone else's mode change or disarm (a pilot, a ground station, the
autopilot's own failsafe) is an ``override``: it stops sending and suspends the goal
(``on_override = "suspend"``) until a Resume or a new goal, or gives the goal up
(``"abort"``: the adapter cancels it with the planner). It never undoes what it did not ask for.

The link, current-estimate and authority states are small state machines written as data (in
the style of h11's ``_state.py``): :data:`LINK_TRANSITIONS`, :data:`CURRENT_TRANSITIONS` and
:data:`AUTHORITY_TRANSITIONS` map (state, what was observed) to the next state and the name of
the Notice that transition raises (:data:`NOTICES`); a pair absent from a table is no change
and no Notice.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

from protocol.messages import (
    ARRIVAL_TOLERANCE,
    DEFAULT_VELOCITY_SEMANTICS,
    MAX_SPEED,
    VELOCITY_SEMANTICS,
    CurrentEstimate,
    Dvl,
    Notice,
    Plan,
    Setpoint,
    VelocitySemantics,
)
from services.controller.compensation import Feasibility, best_reachable, compensate, feasibility
from services.controller.guidance import PathFollower
from services.controller.navquality import NavQuality, NavQualityMonitor, NavQualitySettings

Vec = tuple[float, ...]
STOP = "stop"  # Plan.reason of a one-waypoint plan: stop following, hold there


@dataclass(frozen=True, slots=True, kw_only=True)
class ControllerSettings:
    compensation: bool = True  # False: the paper's BNNP baseline
    max_speed: float = 2.0  # vehicle's top speed through the water [m/s]
    hold_speed: float = 0.5  # speed used to return to a hold point [m/s]
    tolerance: float = ARRIVAL_TOLERANCE  # arrival radius [m] (the planner's)
    lookahead: float = 0.8  # [m]
    slowdown_time: float = 2.0  # [s] the goal ramp is this many seconds of the plan's speed long
    current_stale: float = 2.0  # [s] estimate age that raises a warning
    current_hold: float = 10.0  # [s] after that, v_cur falls back to zero
    link_timeout: float = 3.0  # [s] without a vehicle HEARTBEAT: the link is lost
    # [s] without a valid bottom track from the DVL the autopilot navigates on: hold (0 = never)
    dvl_timeout: float = 1.0
    # what the vehicle takes a velocity setpoint to mean: over_ground (ArduSub's GUIDED, and the
    # default for MAVLink autopilots: the controller sends the feasible over-ground velocity along
    # the path) or water_relative (the paper's idealised vehicle: it sends v_plan = v_d - v_cur)
    semantics: VelocitySemantics = DEFAULT_VELOCITY_SEMANTICS
    infeasible: str = "hold"  # no positive speed along the path: hold | continue | abort
    feasible_margin: float = 0.05  # feasibility returns only within max_speed * (1 - this)
    # slow down for an uncertain current: the plan's v_d is scaled by
    # max(0, 1 - k max(0, sigma - floor) / v) (v the plan's speed, sigma the estimate's filter
    # 1-sigma magnitude grown by sigma_growth per second of its age, floor the uncertainty of a settled
    # estimate, which costs no speed: a 0.1 m/s survey is not slowed by sigma 0.03); k = 0 turns
    # it off
    uncertainty_gain: float = 1.0
    sigma_growth: float = 0.05  # [m/s per s]
    uncertainty_floor: float = 0.05  # [m/s]
    # the heading commanded with each setpoint when the goal gives none: "free" (none: the
    # vehicle keeps its own, ArduSub holds it) or "path" (face along v_d); a goal's heading wins
    heading: str = "free"
    # cross-track feedback of the path follower [1/s] (services.controller.guidance, item 5),
    # horizontal and vertical: None = by the semantics, CROSS_GAIN (3 /s, 1 /s vertically) for
    # over_ground (a slow velocity loop) and 0 for water_relative; at most cross_max [m/s]
    cross_gain: float | None = None
    cross_gain_z: float | None = None
    cross_max: float = 1.0
    # what goes to the vehicle: "velocity" (velocity-only SET_POSITION_TARGET_LOCAL_NED) or
    # "position_velocity" (the path's progress point as the position target, the sent velocity as
    # its feed-forward: the autopilot's own position loop closes the cross-track, over_ground only);
    # None = by the semantics (:data:`DEFAULT_SETPOINT`)
    setpoint: str | None = None
    # [m] the depth (NED z of the local frame, down) a 2D plan is flown at: its position targets'
    # z, and a velocity-only setpoint's vz closes on it (the vertical cross-track gain); None: the
    # depth the vehicle has when the controller begins sending. ArduSub re-zeroes its depth
    # whenever the pressure sensor reads above its zero (Sub::read_barometer), so a vehicle held at
    # the surface where it booted ratchets its zero upwards and climbs out of the water
    # (docs/ardusub.md): a 2D plan on ArduSub is flown below the surface
    depth: float | None = None
    # someone else changed the mode or disarmed while the controller had the vehicle: "suspend"
    # the goal until a Resume (or a new goal), or "abort" it (cancelled with the planner)
    on_override: str = "suspend"
    # the navigation-quality speed law's thresholds (services.controller.navquality, docs/faults.md)
    nav: NavQualitySettings = NavQualitySettings()

    def __post_init__(self) -> None:
        if self.on_override not in OVERRIDE_ACTIONS:
            raise ValueError(f"on_override must be one of {', '.join(OVERRIDE_ACTIONS)}, "
                             f"got {self.on_override!r}")
        if self.semantics not in VELOCITY_SEMANTICS:
            raise ValueError(f"semantics must be one of {', '.join(VELOCITY_SEMANTICS)}, "
                             f"got {self.semantics!r}")
        object.__setattr__(self, "semantics", VelocitySemantics(self.semantics))
        if self.infeasible not in INFEASIBLE_ACTIONS:
            raise ValueError(f"infeasible must be one of {', '.join(INFEASIBLE_ACTIONS)}, "
                             f"got {self.infeasible!r}")
        if isinstance(self.dvl_timeout, bool) or not isinstance(self.dvl_timeout, (int, float)) or not (
                math.isfinite(self.dvl_timeout) and self.dvl_timeout >= 0.0):
            raise ValueError(f"dvl_timeout must be a finite number of seconds >= 0, got {self.dvl_timeout!r}")
        for name in ("cross_gain", "cross_gain_z"):
            x = getattr(self, name)
            if x is not None and (isinstance(x, bool) or not isinstance(x, (int, float))
                                  or not math.isfinite(x) or x < 0.0):
                raise ValueError(f"{name} must be a finite number >= 0 [1/s] (or None: by the "
                                 f"semantics), got {x!r}")
        d = self.depth
        if d is not None and (isinstance(d, bool) or not isinstance(d, (int, float))
                              or not math.isfinite(d) or not 0.0 <= d <= 11000.0):
            raise ValueError(f"depth must be a number of metres in [0, 11000] (or None: the depth the "
                             f"vehicle has), got {self.depth!r}")
        if not (isinstance(self.cross_max, (int, float)) and math.isfinite(self.cross_max)
                and self.cross_max > 0.0):
            raise ValueError(f"cross_max must be a finite number > 0 [m/s], got {self.cross_max!r}")
        for name in ("uncertainty_gain", "sigma_growth", "uncertainty_floor"):
            x = getattr(self, name)
            if not (isinstance(x, (int, float)) and math.isfinite(x) and x >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {x!r}")
        if not 0.0 <= self.feasible_margin < 1.0:
            raise ValueError(f"feasible_margin must lie in [0, 1), got {self.feasible_margin!r}")
        if self.heading not in HEADING_MODES:
            raise ValueError(f"heading must be one of {', '.join(HEADING_MODES)}, got {self.heading!r}")
        if self.setpoint is not None and self.setpoint not in SETPOINT_KINDS:
            raise ValueError(f"setpoint must be one of {', '.join(SETPOINT_KINDS)}, got {self.setpoint!r}")
        if self.setpoint == POSITION_VELOCITY and self.semantics != VelocitySemantics.OVER_GROUND:
            raise ValueError("setpoint position_velocity needs an over_ground vehicle (a position target "
                             "is over ground); use setpoint velocity with water_relative")

    @property
    def setpoint_kind(self) -> str:
        """``setpoint``, or by the semantics when None (:data:`DEFAULT_SETPOINT`)."""
        return self.setpoint if self.setpoint is not None else DEFAULT_SETPOINT[self.semantics]


#: [1/s] the path follower's cross-track feedback on an over-ground vehicle (ArduSub GUIDED); see
#: services.controller.guidance, item 5, for the measurements
CROSS_GAIN = (3.0, 1.0)  # (horizontal, vertical)
HEADING_MODES = ("free", "path")
VELOCITY, POSITION_VELOCITY = "velocity", "position_velocity"

#: [s] a vehicle position older than this (the telemetry stalled: a busy autopilot or link) makes a
#: ``position_velocity`` setpoint's velocity its component along the path at the progress point: the
#: velocity of a stale position carries a cross-track correction for where the vehicle was, and ArduSub
#: moves the position target on along it until the next target (twice its velocity per loop), so a
#: stalled stream of such targets drove the vehicle across the path and 1-2.4 m beyond it (the
#: project's simulator stopped for 0.6 s while another process loaded the cores); the position target
#: on the path corrects the cross-track itself. Three periods of the 20 Hz telemetry.
STALE_POSITION = 0.15
SETPOINT_KINDS = (VELOCITY, POSITION_VELOCITY)
#: the setpoint kind of each semantics when ``setpoint`` is not given
DEFAULT_SETPOINT: dict[str, str] = {VelocitySemantics.OVER_GROUND: VELOCITY,
                                    VelocitySemantics.WATER_RELATIVE: VELOCITY}
PATH_HEADING_MIN_SPEED = 0.05  # [m/s] slower than this, "path" keeps the last heading
MIN_LOOKAHEAD = 0.2  # [m] the shortest carrot distance (slow plans; see ControllerCore.lookahead)
INFEASIBLE_ACTIONS = ("hold", "continue", "abort")
OVERRIDE_ACTIONS = ("suspend", "abort")


class LinkState(Enum):
    UNKNOWN = "unknown"  # no vehicle HEARTBEAT yet: nothing can be lost
    OK = "ok"
    LOST = "lost"


class CurrentState(Enum):
    NONE = "none"  # no estimate yet
    FRESH = "fresh"
    STALE = "stale"  # old, or the estimator is gone: the last estimate is kept
    ZERO = "zero"  # older than current_hold: v_cur = 0


class Authority(Enum):
    """Whether the controller may command the vehicle (docs/faults.md)."""

    IDLE = "idle"  # nothing asked of the controller: it never engages the vehicle
    ENGAGING = "engaging"  # an operator's goal or Resume: it asks for GUIDED + arming
    ADOPTING = "adopting"  # a plan made before this controller started: flown if already engaged
    ENGAGED = "engaged"  # the vehicle is GUIDED and armed for it: setpoints go out
    SUSPENDED = "suspended"  # someone else took the vehicle: nothing is sent or asked


#: (authority, what happened) -> (next authority, Notice name or None). What happened: ``goal``
#: (the first plan of a new goal), ``adopt`` (a new goal's plan made before the controller
#: started: a restarted controller, no operator's action), ``engaged`` (the vehicle is GUIDED and
#: armed), ``taken`` (it is not, after the controller had it, or after a step of its engagement
#: was undone), ``resume``, ``stop`` (the goal ended without arrival: a cancel, no path left).
AUTHORITY_TRANSITIONS: dict[tuple[Authority, str], tuple[Authority, str | None]] = {
    **{(a, "goal"): (Authority.ENGAGING, None) for a in Authority},
    **{(a, "adopt"): (Authority.ADOPTING, None) for a in Authority},
    (Authority.ENGAGING, "engaged"): (Authority.ENGAGED, None),
    (Authority.ADOPTING, "engaged"): (Authority.ENGAGED, None),
    (Authority.SUSPENDED, "engaged"): (Authority.SUSPENDED, None),  # the pilot's GUIDED is theirs
    (Authority.ENGAGED, "taken"): (Authority.SUSPENDED, "override"),
    (Authority.ENGAGING, "taken"): (Authority.SUSPENDED, "override"),
    (Authority.ADOPTING, "taken"): (Authority.SUSPENDED, "not_engaged"),
    (Authority.SUSPENDED, "resume"): (Authority.ENGAGING, "resumed"),
    (Authority.IDLE, "resume"): (Authority.IDLE, "resume_ignored"),
    (Authority.ENGAGING, "resume"): (Authority.ENGAGING, "resume_ignored"),
    (Authority.ADOPTING, "resume"): (Authority.ENGAGING, "resumed"),
    (Authority.ENGAGED, "resume"): (Authority.ENGAGED, "resume_ignored"),
    (Authority.ENGAGING, "stop"): (Authority.IDLE, None),
    (Authority.ADOPTING, "stop"): (Authority.IDLE, None),
    (Authority.SUSPENDED, "stop"): (Authority.IDLE, None),
}

#: (link state, HEARTBEAT within link_timeout) -> (next state, Notice name or None)
LINK_TRANSITIONS: dict[tuple[LinkState, bool], tuple[LinkState, str | None]] = {
    (LinkState.UNKNOWN, True): (LinkState.OK, None),
    (LinkState.OK, False): (LinkState.LOST, "link_lost"),
    (LinkState.LOST, True): (LinkState.OK, "link_back"),
}

#: (current state, the state the estimate's age and the estimator's presence call for)
#: -> (next state, Notice name or None)
CURRENT_TRANSITIONS: dict[tuple[CurrentState, CurrentState], tuple[CurrentState, str | None]] = {
    (CurrentState.NONE, CurrentState.FRESH): (CurrentState.FRESH, None),
    (CurrentState.NONE, CurrentState.STALE): (CurrentState.STALE, "current_stale"),
    (CurrentState.NONE, CurrentState.ZERO): (CurrentState.ZERO, "current_zero"),
    (CurrentState.FRESH, CurrentState.STALE): (CurrentState.STALE, "current_stale"),
    (CurrentState.FRESH, CurrentState.ZERO): (CurrentState.ZERO, "current_zero"),
    (CurrentState.STALE, CurrentState.FRESH): (CurrentState.FRESH, "current_back"),
    (CurrentState.STALE, CurrentState.ZERO): (CurrentState.ZERO, "current_zero"),
    (CurrentState.ZERO, CurrentState.FRESH): (CurrentState.FRESH, "current_back"),
    (CurrentState.ZERO, CurrentState.STALE): (CurrentState.STALE, "current_stale"),
}


@dataclass(frozen=True, slots=True)
class _Context:
    """What a Notice's text may say."""

    settings: ControllerSettings
    age: float  # [s] of the last current estimate
    estimator_alive: bool
    goal_id: str | None = None  # the goal the authority change is about
    vehicle: tuple[str, bool] = ("", False)  # (mode, armed) seen now
    before: tuple[str, bool] = ("", False)  # (mode, armed) while the controller had it
    why: str | None = None  # a Resume's reason, or why one was ignored


def _current_stale(c: _Context) -> Notice:
    why = "gone" if not c.estimator_alive else f"silent for {c.age:.1f} s"
    return Notice(kind="warning", level="warning",
                  message=f"current estimator {why}: keeping the last estimate "
                          f"for up to {c.settings.current_hold:g} s")


def _state_text(mode: str, armed: bool) -> str:
    return f"{mode or 'unknown mode'}, {'armed' if armed else 'disarmed'}"


def _override(c: _Context) -> Notice:
    what = f"goal {c.goal_id}" if c.goal_id else "the hold"
    then = ("suspended: `uuv resume` continues it, a new goal replaces it"
            if c.settings.on_override == "suspend" else "aborted (cancelled with the planner)")
    return Notice(kind="override", level="warning", goal_id=c.goal_id,
                  message=f"vehicle taken over: now {_state_text(*c.vehicle)} (was "
                          f"{_state_text(*c.before)}); stopped sending setpoints, {what} {then}",
                  data={"mode": c.vehicle[0], "armed": c.vehicle[1], "previous_mode": c.before[0],
                        "previous_armed": c.before[1], "action": c.settings.on_override})


def _not_engaged(c: _Context) -> Notice:
    return Notice(kind="warning", level="warning", goal_id=c.goal_id,
                  message=f"goal {c.goal_id} was planned before this controller started and the vehicle "
                          f"is {_state_text(*c.vehicle)}, not GUIDED and armed: not engaging it; "
                          "`uuv resume` flies it",
                  data={"mode": c.vehicle[0], "armed": c.vehicle[1]})


#: The Notice of each named transition.
NOTICES: dict[str, Callable[[_Context], Notice]] = {
    "link_lost": lambda c: Notice(kind="failsafe", level="error",
                                  message=f"vehicle link lost (no HEARTBEAT for "
                                          f"{c.settings.link_timeout:g} s): stopped sending setpoints"),
    "link_back": lambda c: Notice(kind="failsafe", level="info", message="vehicle link back"),
    "current_stale": _current_stale,
    "current_zero": lambda c: Notice(kind="failsafe", level="warning",
                                     message="no current estimate: holding position until estimates "
                                             "return (the current is unknown; not compensated)"),
    "current_back": lambda c: Notice(kind="warning", level="info", message="current estimates are back"),
    "override": _override,
    "not_engaged": _not_engaged,
    "resumed": lambda c: Notice(kind="resumed", level="info", goal_id=c.goal_id,
                                message=f"{'goal ' + c.goal_id if c.goal_id else 'the hold'} resumed"
                                        f"{': ' + c.why if c.why else ''}: engaging the vehicle"),
    "resume_ignored": lambda c: Notice(kind="warning", level="warning", goal_id=c.goal_id,
                                       message=f"resume ignored: {c.why}"),
}


@dataclass(frozen=True, slots=True, kw_only=True)
class TickResult:
    command: Vec | None  # through-water velocity, NED [m/s], 3 components; None = send nothing
    setpoint: Setpoint | None
    notes: tuple[Notice, ...] = ()
    want_engaged: bool = False  # ask the vehicle for GUIDED + arming (an operator asked for it)
    heading: float | None = None  # [deg] heading to command with it; None: the vehicle keeps its own
    cancel: str | None = None  # an override aborted this goal: cancel it with the planner
    # the position target [m] NED in the local frame sent with ``command`` as its feed-forward
    # (setpoint position_velocity: the path's progress point); None: a velocity-only setpoint
    position: Vec | None = None


class ControllerCore:
    def __init__(self, settings: ControllerSettings, *, started: float = -math.inf) -> None:
        """``started`` [s]: when the controller started; a new goal's plan made before then is
        not an operator's action (see :class:`Authority`)."""
        self.s = settings
        self.started = started
        self.authority = Authority.IDLE
        self.authority_goal: str | None = None  # the goal the authority is about (None: a hold)
        self._had: tuple[str, bool] = ("", False)  # (mode, armed) while the controller had it
        self._steps: tuple[bool, bool] = (False, False)  # GUIDED / armed seen while engaging
        self._aborted_goals: set[str] = set()  # goals an override aborted: their plans are not flown
        self.plan: Plan | None = None
        self.follower: PathFollower | None = None
        self.hold: PathFollower | None = None
        self.hold_point: Vec | None = None
        self.estimate: CurrentEstimate | None = None
        self.estimate_rx: float = -math.inf  # [s] when the last estimate arrived
        self.estimator_alive = False
        self.current_state = CurrentState.NONE
        self.link_state = LinkState.UNKNOWN
        self.reached: set[tuple[str, int, float]] = set()  # plans flown to the end
        self._stopped: tuple[str, int, float] | None = None  # the last stop plan obeyed
        self.last_command: Vec | None = None
        self._blind_hold: PathFollower | None = None  # holding while the current is unknown
        self.feasible = True  # a positive speed along the path is reachable in the current
        self._aborted: str | None = None  # goal id held for infeasibility (--infeasible abort)
        self.heading: float | None = None  # [deg] the last heading commanded (kept while holding)
        self.arrived: tuple[str, float] | None = None  # (goal id, distance [m]) of the last plan flown
        self._depth: float | None = None  # [m] the depth a 2D plan's position targets hold (latched)
        self.nav = NavQualityMonitor(settings.nav)
        # the DVL watch: does the autopilot navigate on external navigation (its EKF3 source
        # parameters; None: not known yet), is a bottom-tracking DVL on the bus, its last valid report
        self.external_nav: bool | None = None
        self._dvl_rx: float | None = None  # [s] the first bottom-tracking report, then each valid one
        self._dvl_valid = False  # a valid bottom track since the watch began

    @property
    def cross_gain(self) -> tuple[float, float]:
        """The path follower's cross-track feedback (horizontal, vertical) [1/s]: the settings'
        ``cross_gain`` / ``cross_gain_z``, or by the semantics (:data:`CROSS_GAIN` over ground, 0
        through the water); ``cross_gain_z`` defaults to ``cross_gain`` when only that is given."""
        og = self.s.semantics == VelocitySemantics.OVER_GROUND
        h = self.s.cross_gain if self.s.cross_gain is not None else (CROSS_GAIN[0] if og else 0.0)
        z = self.s.cross_gain_z if self.s.cross_gain_z is not None else (
            self.s.cross_gain if self.s.cross_gain is not None else (CROSS_GAIN[1] if og else 0.0))
        return float(h), float(z)

    def _follower(self, waypoints: object, speed: float, *, lookahead: float | None = None,
                  slowdown_radius: float = 2.0) -> PathFollower:
        """A path follower (a plan, or a one-point hold) with the tolerance, ``lookahead`` [m]
        (default the settings'), ``slowdown_radius`` [m] and the cross-track feedback of the
        semantics (for a hold point: a position gain towards it)."""
        h, z = self.cross_gain
        return PathFollower(waypoints, speed,  # type: ignore[arg-type]
                            lookahead=self.s.lookahead if lookahead is None else lookahead,
                            tolerance=self.s.tolerance, slowdown_radius=slowdown_radius,
                            cross_gain=h, cross_gain_z=z, cross_max=self.s.cross_max)

    # ----------------------------------------------------------------- inputs
    @staticmethod
    def _identity(plan: Plan) -> tuple[str, int, float]:
        """A plan is (goal id, revision, stamp): the planner re-sends the same Plan every second,
        while a restarted planner (seq from 0 again) or a reused goal id makes a new stamp."""
        return (plan.goal_id, plan.seq, plan.stamp)

    def on_plan(self, plan: Plan, now: float) -> bool:
        """Adopt ``plan`` if it is new; True when adopted.

        A re-sent copy of the plan being flown, or of one already flown to its end, is ignored.
        A new plan for a goal already reached (a restarted planner re-adopting a goal whose
        arrival it missed) is adopted: the vehicle is within tolerance of its end, so the next
        tick finds the plan flown again and holds (the planner ends the goal from nav).
        """
        ident = self._identity(plan)
        if (self.plan is not None and ident == self._identity(self.plan)) or ident in self.reached:
            return False
        if plan.reason == STOP:  # the goal was cancelled or has no path left: hold
            if ident == self._stopped:
                return False
            self._stopped = ident
            self.plan, self.follower = None, None
            self.hold_point = tuple(plan.waypoints[0])
            self.hold = self._follower([self.hold_point], self.s.hold_speed)
            if plan.goal_id == self.authority_goal:
                self._authority("stop", now)
            return True
        if plan.goal_id in self._aborted_goals:
            return False
        if plan.goal_id != self.authority_goal:  # a new goal: an operator's action, unless it is old
            self.authority_goal = plan.goal_id
            self.feasible = True  # each goal learns the feasibility that applies to it
            self._authority("adopt" if plan.stamp < self.started else "goal", now)
        self.plan = plan
        self.follower = self._follower(plan.waypoints, plan.speed, lookahead=self.lookahead(plan.speed),
                                       slowdown_radius=self.slowdown_radius(plan.speed))
        self.hold = None
        return True

    # ----------------------------------------------------------------- who commands the vehicle
    def _authority(self, what: str, now: float, *, vehicle: tuple[str, bool] = ("", False),
                   why: str | None = None) -> list[Notice]:
        nxt, notice = AUTHORITY_TRANSITIONS.get((self.authority, what), (self.authority, None))
        if nxt is Authority.ENGAGING and self.authority is not Authority.ENGAGING:
            self._steps = (False, False)
        self.authority = nxt
        if notice is None:
            return []
        return [NOTICES[notice](_Context(self.s, now - self.estimate_rx, self.estimator_alive,
                                         goal_id=self.authority_goal, vehicle=vehicle,
                                         before=self._had, why=why))]

    @property
    def want_engaged(self) -> bool:
        """An operator asked for the vehicle and it is not yet GUIDED and armed."""
        return self.authority is Authority.ENGAGING

    def on_resume(self, goal_id: str | None, reason: str | None, now: float) -> list[Notice]:
        """An operator's Resume: engage again for the suspended goal (or hold); with ``goal_id``
        only if that is the one suspended."""
        if self.authority is Authority.SUSPENDED and goal_id is not None and goal_id != self.authority_goal:
            return [Notice(kind="warning", level="warning", goal_id=goal_id,
                           message=f"resume of goal {goal_id} ignored: the suspended goal is "
                                   f"{self.authority_goal or 'a hold'}")]
        why = {Authority.IDLE: "nothing is suspended",
               Authority.ENGAGING: "the vehicle is being engaged already",
               Authority.ENGAGED: "the controller has the vehicle already"}.get(self.authority, reason)
        return self._authority("resume", now, why=why)

    def _observe(self, now: float, mode: str, armed: bool) -> list[Notice]:
        """The vehicle's mode and arming seen on a tick with the link up: authority changes."""
        engaged = armed and mode == "GUIDED"
        a = self.authority
        if engaged:
            self._had = (mode, armed)
        if a is Authority.ENGAGING:
            g, r = self._steps
            # a step of the engagement that someone undid (GUIDED left, or disarmed in GUIDED)
            undone = (g and mode != "GUIDED") or (r and not armed)
            self._steps = (g or mode == "GUIDED", r or (armed and mode == "GUIDED"))
            if undone:
                self._had = ("GUIDED", r)
                return self._taken(now, mode, armed)
        if engaged:
            return self._authority("engaged", now)
        if a in (Authority.ENGAGED, Authority.ADOPTING):
            return self._taken(now, mode, armed)
        return []

    def _taken(self, now: float, mode: str, armed: bool) -> list[Notice]:
        notes = self._authority("taken", now, vehicle=(mode, armed))
        if self.authority is Authority.SUSPENDED and self.s.on_override == "abort" and any(
                n.kind == "override" for n in notes):
            if self.authority_goal is not None:
                self._aborted_goals.add(self.authority_goal)
            self.authority = Authority.IDLE
            self.plan, self.follower, self.hold = None, None, None
        return notes

    def lookahead(self, speed: float) -> float:
        """The carrot distance [m] for a plan at ``speed`` [m/s]: ``lookahead`` at 1 m/s and
        faster; slower plans shorten it in proportion down to MIN_LOOKAHEAD, so the carrot law's
        rate ``speed / lookahead`` (how fast a cross-track error closes, and how far a corner is
        cut) stays what it is at 1 m/s: at 0.1 m/s a 0.8 m carrot would cut a 45 degree corner by
        0.2 m."""
        return min(self.s.lookahead, max(MIN_LOOKAHEAD, self.s.lookahead * speed / 1.0))

    def slowdown_radius(self, speed: float) -> float:
        """The goal ramp [m] for a plan at ``speed`` [m/s]: ``slowdown_time * speed`` (a stopping
        distance grows with the speed: 2 m at 1 m/s), at least twice the arrival tolerance, so a
        0.1 m/s survey ramps over 0.5 m, not the 2 m that would take it 40 s."""
        return max(2.0 * self.s.tolerance, self.s.slowdown_time * speed)

    def on_current(self, est: CurrentEstimate, now: float) -> None:
        if est.valid:
            self.estimate = est
            self.estimate_rx = now

    def on_dvl(self, msg: Dvl, now: float) -> None:
        """A DVL report: bottom tracking arms the watch, each valid bottom velocity feeds it; a
        water-tracking DVL gives the autopilot no navigation, so it stops the watch."""
        if msg.tracking != "bottom":
            self._dvl_rx, self._dvl_valid = None, False
            return
        if msg.valid and msg.bottom_velocity is not None:
            self._dvl_rx, self._dvl_valid = now, True
        elif self._dvl_rx is None:
            self._dvl_rx = now

    def dvl_lost(self, now: float) -> str | None:
        """Why the DVL the autopilot navigates on is not usable at ``now``, or None: it is, no
        DVL is on the bus, the autopilot does not navigate on external navigation (or that is not
        known yet), or the watch is off (``dvl_timeout`` 0)."""
        t = self.s.dvl_timeout
        if t <= 0.0 or not self.external_nav or self._dvl_rx is None:
            return None
        age = now - self._dvl_rx
        if age <= t:
            return None
        return (f"had no valid bottom track for {age:.1f} s" if self._dvl_valid
                else f"given no valid bottom track in {age:.1f} s")

    def on_estimator_presence(self, alive: bool) -> None:
        self.estimator_alive = alive

    # ----------------------------------------------------------------- the current
    def _context(self, now: float) -> _Context:
        return _Context(self.s, now - self.estimate_rx, self.estimator_alive)

    def _current(self, ndim: int, now: float) -> tuple[Vec, list[Notice]]:
        notes: list[Notice] = []
        age = now - self.estimate_rx
        est = self.estimate
        if est is None:
            observed = CurrentState.NONE
        elif age <= self.s.current_stale and self.estimator_alive:
            observed = CurrentState.FRESH
        elif age <= self.s.current_hold:
            observed = CurrentState.STALE
        else:
            observed = CurrentState.ZERO
        nxt, notice = CURRENT_TRANSITIONS.get((self.current_state, observed), (self.current_state, None))
        self.current_state = nxt
        if notice is not None:
            notes.append(NOTICES[notice](self._context(now)))
        if est is None or self.current_state is CurrentState.ZERO:
            return (0.0,) * ndim, notes
        v = tuple(est.velocity[:ndim]) + (0.0,) * max(0, ndim - len(est.velocity))
        return v, notes

    def sigma(self, now: float) -> float | None:
        """The current estimate's uncertainty at ``now``: the magnitude of its filter's 1-sigma
        [m/s] (``filter_sigma``: without the thrust model's systematic part, a bias that slowing
        down does not reduce) plus ``sigma_growth`` per second since it arrived; None while the
        current is unknown (no estimate, or older than ``current_hold``)."""
        est = self.estimate
        if est is None or self.current_state is CurrentState.ZERO:
            return None
        base = math.sqrt(sum(x * x for x in est.filter_sigma))
        return base + self.s.sigma_growth * max(0.0, now - self.estimate_rx)

    def uncertainty_scale(self, now: float) -> float:
        """``max(0, 1 - k max(0, sigma - floor) / v)`` (k ``uncertainty_gain``, floor
        ``uncertainty_floor``, v the plan's speed): the factor on the plan's v_d for an uncertain
        current; 1.0 before any estimate (unchanged from the paper: v_cur = 0 until the estimator
        first reports)."""
        sig = self.sigma(now)
        if sig is None or self.plan is None:
            return 1.0
        excess = max(0.0, sig - self.s.uncertainty_floor)
        return max(0.0, 1.0 - self.s.uncertainty_gain * excess / self.plan.speed)

    # ----------------------------------------------------------------- a tick
    def tick(self, now: float, position: Vec, link_ok: bool, engaged: bool, *,
             mode: str | None = None, armed: bool | None = None,
             have_position: bool = True, ekf: tuple[int, float] | None = None,
             position_age: float = 0.0) -> TickResult:
        """One control step at ``position`` (NED [m], 3 components). ``engaged``: the vehicle
        is GUIDED and armed (``mode`` / ``armed``, when given, say what it is instead, for the
        events); ``have_position``: ``position`` is a fresh estimate (else nothing is sent);
        ``ekf``: the autopilot's latest fresh EKF_STATUS_REPORT as (flags, pos_horiz_variance),
        None when there is none (the speed law of :mod:`services.controller.navquality`);
        ``position_age`` [s]: how old ``position`` is (a ``position_velocity`` setpoint's velocity is
        then only its component along the path, see :data:`STALE_POSITION`)."""
        notes: list[Notice] = []
        nxt, notice = LINK_TRANSITIONS.get((self.link_state, bool(link_ok)), (self.link_state, None))
        self.link_state = nxt
        if notice is not None:
            notes.append(NOTICES[notice](self._context(now)))
        goal_before = self.authority_goal
        if self.link_state is LinkState.OK:
            if mode is None:
                mode = "GUIDED" if engaged else ""
            if armed is None:
                armed = bool(engaged)
            notes += self._observe(now, mode, armed)
        cancel = goal_before if (self.authority is Authority.IDLE and goal_before is not None
                                 and goal_before in self._aborted_goals
                                 and any(n.kind == "override" for n in notes)) else None
        if (self.link_state is not LinkState.OK or self.authority is not Authority.ENGAGED
                or not engaged or not have_position):
            self._depth = None
            return TickResult(command=None, setpoint=None, notes=tuple(notes),
                              want_engaged=self.want_engaged, cancel=cancel)

        follower, goal_id, speed = self.follower, None, self.s.hold_speed
        goal_heading = self.plan.heading if self.plan is not None else None
        if follower is not None and self.plan is not None:
            goal_id = self.plan.goal_id
        ndim = follower.ndim if follower is not None else (
            len(self.plan.waypoints[0]) if self.plan is not None else len(self.hold_point or position))
        pos = tuple(position[:ndim])
        if follower is None:
            if self.hold is None:
                self.hold_point = pos
                self.hold = self._follower([pos], speed)
            follower = self.hold
        v_cur, cn = self._current(ndim, now)
        notes += cn
        notes += self.nav.update(ekf, goal_id, self.dvl_lost(now))
        if follower is self.follower and self.current_state is CurrentState.ZERO:
            if self._blind_hold is None:  # the current is unknown: hold here, resume when known
                self._blind_hold = self._follower([pos], self.s.hold_speed)
            follower = self._blind_hold
        else:
            self._blind_hold = None
        g = follower.command(pos)
        v_d = g.v_desired
        n_d = math.sqrt(sum(x * x for x in v_d))
        if n_d > MAX_SPEED:  # a 20 m/s plan plus the cross-track feedback: no UUV command is faster
            v_d = tuple(x * MAX_SPEED / n_d for x in v_d)
        if follower is self.follower and self.s.compensation:  # BNNP ignores the current
            k = self.uncertainty_scale(now)  # once per tick, not per axis
            v_d = tuple(k * x for x in v_d)
        nav_hold = self.nav.state is NavQuality.HOLD
        v_d = tuple(self.nav.scale * x for x in v_d)
        c = compensate(v_d, v_cur, max_speed=self.s.max_speed)  # the paper's v_plan
        sent, saturated, on_path, fn = self._choose(v_d, v_cur, c.v_plan, c.saturated, goal_id)
        notes += fn
        if follower is self.follower and g.arrived and self.plan is not None:
            # the plan is flown: hold at its end. The planner alone ends the goal (goal_reached),
            # from the same nav within the same tolerance: one decider, one ending event
            self.reached.add(self._identity(self.plan))
            self.arrived = (self.plan.goal_id, g.distance_to_go)
            self.plan, self.follower = None, None
            self.hold_point = tuple(self._goal_point(follower))
            # from now on the position target is the goal point
            follower = self.hold = self._follower([self.hold_point], self.s.hold_speed)
        target = self._position_target(follower, g.progress, on_path and not nav_hold, position)
        if target is not None and position_age > STALE_POSITION:
            sent = along_path(follower, g.progress, sent)
        cmd = tuple(sent) + (0.0,) * (3 - ndim)
        if ndim == 2 and target is None and self.s.depth is not None and len(position) > 2:
            cmd = (cmd[0], cmd[1], self._depth_rate(float(position[2])))
        self.last_command = cmd
        heading = self._heading(v_d, goal_heading)
        sp = Setpoint(stamp=now, goal_id=goal_id, v_desired=c.v_desired, v_current=c.v_current,
                      v_plan=c.v_plan, compensation=self.s.compensation, saturated=saturated,
                      cross_track=g.cross_track, distance_to_go=g.distance_to_go, v_sent=tuple(sent),
                      semantics=self.s.semantics, feasible=self.feasible, heading=heading)
        return TickResult(command=cmd, setpoint=sp, notes=tuple(notes), want_engaged=self.want_engaged,
                          heading=heading, position=target)

    def _position_target(self, follower: PathFollower, progress: float, on_path: bool,
                         position: Vec) -> Vec | None:
        """The position target [m] NED of a ``position_velocity`` setpoint: the follower's progress
        point (the path point nearest the vehicle, or the hold point); a 2D plan's at ``depth``, or at
        the depth latched when the controller began sending. None (a velocity-only setpoint) for ``velocity``,
        and while what is sent is not the velocity along the path (``on_path`` false: an infeasible
        current's hold or full speed), so that the autopilot is not pulled back to the path then."""
        if self.s.setpoint_kind != POSITION_VELOCITY:
            return None
        if self._depth is None:
            self._depth = (self.s.depth if self.s.depth is not None
                           else float(position[2]) if len(position) > 2 else 0.0)
        if not on_path:
            return None
        foot = tuple(float(x) for x in follower.point_at(progress))
        return foot if len(foot) == 3 else (foot[0], foot[1], self._depth)

    def _depth_rate(self, z: float) -> float:
        """[m/s] down: a velocity-only setpoint's vz for a 2D plan at ``depth``, the vertical
        cross-track law (its gain, :data:`CROSS_GAIN`'s when that is 0), at most ``cross_max``."""
        assert self.s.depth is not None
        k = self.cross_gain[1] or CROSS_GAIN[1]
        return max(-self.s.cross_max, min(self.s.cross_max, k * (self.s.depth - z)))

    def _heading(self, v_d: Vec, goal_heading: float | None) -> float | None:
        """The heading [deg] to command: the goal's; else with ``heading = "path"`` the direction
        of v_d over ground (the last one while slower than PATH_HEADING_MIN_SPEED, e.g. holding);
        else the last commanded one, so a vehicle that reached a goal with a heading keeps it
        while it holds there; None before any."""
        if goal_heading is not None:
            self.heading = goal_heading
        elif self.s.heading == "path" and math.hypot(v_d[0], v_d[1]) >= PATH_HEADING_MIN_SPEED:
            self.heading = math.degrees(math.atan2(v_d[1], v_d[0])) % 360.0
        return self.heading

    # ----------------------------------------------------------------- what to send
    def _choose(self, v_d: Vec, v_cur: Vec, v_plan: Vec, saturated: bool,
                goal_id: str | None) -> tuple[Vec, bool, bool, list[Notice]]:
        """(the velocity to send, saturated, along the path, notices) for the vehicle's semantics;
        "along the path": v_d itself or scaled (not an infeasible current's action).

        BNNP (compensation off): v_d as is (shortened to max_speed). Else feasible:
        ``water_relative`` v_plan, ``over_ground`` s * v_d (s from :func:`feasibility`);
        infeasible: the configured action (hold: zero over ground / -v_cur clipped through the
        water; continue: full speed through the water along v_d's direction; abort: hold for
        the rest of this goal, re-plans included).
        """
        m = self.s.max_speed
        f = feasibility(v_d, v_cur, max_speed=m,
                        margin=0.0 if self.feasible else self.s.feasible_margin)
        notes = self._feasibility_notes(f, goal_id)
        if not self.s.compensation:
            b = compensate(v_d, v_cur, max_speed=m, compensation=False)
            return b.v_plan, b.saturated, True, notes
        over_ground = self.s.semantics == VelocitySemantics.OVER_GROUND
        ident = self.plan.goal_id if self.plan is not None else None
        aborted = ident is not None and ident == self._aborted
        if f.feasible and not aborted:
            if over_ground:
                return tuple(f.scale * x for x in v_d), f.scale < 1.0, True, notes
            return v_plan, saturated, True, notes
        if self.s.infeasible == "continue" and not aborted:
            w, ground = best_reachable(v_d, v_cur, max_speed=m)
            return (ground if over_ground else w), True, False, notes
        if self.s.infeasible == "abort" and ident is not None:
            self._aborted = ident
        if over_ground:
            return (0.0,) * len(v_d), True, False, notes
        nc = math.sqrt(sum(x * x for x in v_cur))
        k = 1.0 if nc <= m else m / nc
        return tuple(-k * x for x in v_cur), nc > m, False, notes

    def _feasibility_notes(self, f: Feasibility, goal_id: str | None) -> list[Notice]:
        if f.feasible == self.feasible:
            return []
        self.feasible = f.feasible
        data = {"cross": round(f.cross, 4), "along": round(f.along, 4), "max_speed": f.max_speed,
                "action": self.s.infeasible, "semantics": self.s.semantics,
                "compensation": self.s.compensation}
        if f.feasible:
            return [Notice(kind="failsafe", level="info", goal_id=goal_id, data=data,
                           message=f"current feasible again: cross {f.cross:.2f} m/s, along "
                                   f"{f.along:+.2f} m/s with max speed {f.max_speed:g} m/s")]
        what = {"hold": "holding", "continue": "continuing at full speed along the path",
                "abort": "goal aborted: holding (cancel the goal, e.g. `uuv cancel`)"}
        action = what[self.s.infeasible] if self.s.compensation else "BNNP: sending v_d as is"
        return [Notice(kind="failsafe", level="error", goal_id=goal_id, data=data,
                       message=f"current too strong: no positive speed along the path is reachable "
                               f"(current across the path {f.cross:.2f} m/s, along it {f.along:+.2f} "
                               f"m/s, max speed through the water {f.max_speed:g} m/s): {action}")]

    @staticmethod
    def _goal_point(f: PathFollower) -> Vec:
        return tuple(float(x) for x in f.points[-1])


def along_path(follower: PathFollower, progress: float, v: Vec) -> Vec:
    """The component of ``v`` along ``follower``'s path at arc length ``progress`` (its horizontal
    direction there for a 2D ``v`` of a 3D path); zero at a single point (a hold) or the path's end."""
    n = len(v)
    a = follower.point_at(progress)
    b = follower.point_at(progress + ALONG_STEP)
    d = [float(b[i] - a[i]) for i in range(min(n, len(a)))]
    nd = math.sqrt(sum(x * x for x in d))
    if nd < 1e-9:
        return (0.0,) * n
    u = [x / nd for x in d] + [0.0] * (n - len(d))
    k = sum(x * y for x, y in zip(v, u, strict=True))
    return tuple(k * x for x in u)


#: [m] the step along the path that gives its direction at a point (:func:`along_path`)
ALONG_STEP = 0.05
