"""Per-goal accounting for the launcher's mission summary (no IO: messages and times in, summaries out).

A goal is accounted from its acceptance (the planner's ``goal_accepted`` event) to its end, the first of
``goal_reached``, ``no_path`` or ``goal_cancelled`` for it (docs/ICD.md: every accepted goal ends with
exactly one of them), or the acceptance of another goal. Only that goal's own inputs count: its plans
(``Plan.goal_id``), and the navigation (``NavState``) and ground truth (``Truth``, simulation only) that
arrive while it is the current goal, whoever sent it (the launcher, ``uuv goal`` or any other program).

- planned length: the length of the goal's first plan [m];
- travelled length: the polyline through the navigation positions [m] (the map's dimension);
- max cross-track: the largest distance [m] from a navigation position to the goal's plan in force
  at that moment (stop plans excluded);
- time: from acceptance to end [s], on the clock of the ``now`` arguments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from protocol.messages import Event, NavState, Plan, Truth
from services.geometry import closest_on_polyline

ENDS = ("goal_reached", "no_path", "goal_cancelled")
REPLACED = "replaced"  # the outcome of a goal that ended because another one was accepted


@dataclass(frozen=True, slots=True, kw_only=True)
class GoalSummary:
    """How one goal went."""

    goal_id: str
    outcome: str  # one of ENDS, or REPLACED
    planned_length: float  # [m] the first plan's; nan without a plan
    travelled: float  # [m]
    max_cross_track: float  # [m]; nan without a navigation sample under a plan
    duration: float  # [s]
    collided: bool | None  # None: no ground truth seen during the goal

    def text(self) -> str:
        collision = "unknown (no ground truth)" if self.collided is None else \
            ("yes" if self.collided else "no")
        return "\n".join([
            f"mission summary: goal {self.goal_id} ({self.outcome})",
            f"  planned length     {self.planned_length:8.3f} m",
            f"  travelled length   {self.travelled:8.3f} m",
            f"  max cross-track    {self.max_cross_track:8.3f} m (against the goal's plan in force)",
            f"  time               {self.duration:8.2f} s",
            f"  collision          {collision}",
        ])


@dataclass(slots=True)
class _Open:
    goal_id: str
    t0: float
    planned_length: float = math.nan
    plan: Plan | None = None  # in force (not a stop plan)
    last: tuple[float, ...] | None = None
    travelled: float = 0.0
    max_cross_track: float = math.nan
    collided: bool | None = None


class GoalLedger:
    """The current goal's accounting. ``ndim`` is the map's dimension (2 or 3): positions are taken
    in it. Feed every event, plan, navigation and truth sample in order of arrival; ``on_event``
    returns the summaries of the goals it ended."""

    def __init__(self, ndim: int) -> None:
        if ndim not in (2, 3):
            raise ValueError(f"ndim must be 2 or 3, got {ndim!r}")
        self.ndim = ndim
        self._open: _Open | None = None
        self._early: Plan | None = None  # a plan that arrived before its goal's acceptance

    @property
    def goal_id(self) -> str | None:
        """The goal being accounted, or None."""
        return self._open.goal_id if self._open else None

    def on_event(self, e: Event, now: float) -> list[GoalSummary]:
        out: list[GoalSummary] = []
        if e.kind == "goal_accepted" and e.goal_id is not None:
            if self._open is not None and self._open.goal_id != e.goal_id:
                out.append(self._close(REPLACED, now))
            if self._open is None:
                self._open = _Open(goal_id=e.goal_id, t0=now)
                early, self._early = self._early, None
                if early is not None and early.goal_id == e.goal_id:
                    self.on_plan(early)
        elif e.kind in ENDS and self._open is not None and e.goal_id == self._open.goal_id:
            out.append(self._close(e.kind, now))
        return out

    def on_plan(self, p: Plan) -> None:
        g = self._open
        if g is None or p.goal_id != g.goal_id:
            self._early = p
            return
        if g.plan is not None and p.seq == g.plan.seq:
            return  # the planner re-sends its plan every second
        if p.reason == "stop":
            g.plan = None
            return
        if math.isnan(g.planned_length):
            g.planned_length = p.length
        g.plan = p

    def on_nav(self, n: NavState) -> None:
        g = self._open
        if g is None:
            return
        pos = tuple(n.position[: self.ndim])
        if g.last is not None:
            g.travelled += math.dist(g.last, pos)
        g.last = pos
        if g.plan is not None:
            d = closest_on_polyline(pos, [w[: self.ndim] for w in g.plan.waypoints])[0]
            g.max_cross_track = d if math.isnan(g.max_cross_track) else max(g.max_cross_track, d)

    def on_truth(self, t: Truth) -> None:
        g = self._open
        if g is not None:
            g.collided = bool(g.collided) or t.collided

    def _close(self, outcome: str, now: float) -> GoalSummary:
        g = self._open
        assert g is not None
        self._open = None
        return GoalSummary(goal_id=g.goal_id, outcome=outcome, planned_length=g.planned_length,
                           travelled=g.travelled, max_cross_track=g.max_cross_track,
                           duration=now - g.t0, collided=g.collided)
