"""What the launcher watches on the bus: the services' presence, the vehicle's navigation, the
current estimate, the setpoints, the truth, the EKF origin, and every goal's plan and events for
its summary (:mod:`deploy.goal_summary`). docs/operating.md, "The launcher"."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import zenoh

from deploy.goal_summary import GoalLedger, GoalSummary
from protocol import keys
from protocol.bus import subscribe_decoded, subscribe_presence
from protocol.messages import CurrentEstimate, Event, NavState, Origin, Plan, Setpoint, Truth


@dataclass(slots=True)
class Monitor:
    """What the launcher watches on the bus (filled from Zenoh callbacks)."""

    ledger: GoalLedger  # per-goal accounting, fed in order of arrival
    lock: threading.Lock = field(default_factory=threading.Lock)
    alive: set[str] = field(default_factory=set)
    nav: NavState | None = None
    current: CurrentEstimate | None = None
    setpoint: Setpoint | None = None
    truth: Truth | None = None  # the latest
    origin: bool = False  # the controller has published the vehicle's EKF origin (Origin)
    new_events: list[Event] = field(default_factory=list)
    new_summaries: list[GoalSummary] = field(default_factory=list)


def watch(session: zenoh.Session, vehicle: str, m: Monitor) -> list[object]:
    """Subscribe ``m`` to ``vehicle``'s keys; the subscribers (undeclare them when done)."""
    def on_plan(p: Plan) -> None:
        m.ledger.on_plan(p)

    def on_event(e: Event) -> None:
        m.new_events.append(e)
        m.new_summaries += m.ledger.on_event(e, time.monotonic())

    def on_truth(t: Truth) -> None:
        m.truth = t
        m.ledger.on_truth(t)

    def on_nav(n: NavState) -> None:
        m.nav = n
        m.ledger.on_nav(n)

    def on_current(c: CurrentEstimate) -> None:
        m.current = c

    def on_setpoint(sp: Setpoint) -> None:
        m.setpoint = sp

    def on_origin(o: Origin) -> None:
        m.origin = True

    return [
        subscribe_decoded(session, keys.origin(vehicle), Origin, on_origin, lock=m.lock),
        subscribe_presence(session, keys.alive_all(vehicle), m.alive, m.lock),
        subscribe_decoded(session, keys.plan(vehicle), Plan, on_plan, lock=m.lock),
        subscribe_decoded(session, keys.event(vehicle), Event, on_event, lock=m.lock),
        subscribe_decoded(session, keys.truth(vehicle), Truth, on_truth, lock=m.lock),
        subscribe_decoded(session, keys.nav(vehicle), NavState, on_nav, lock=m.lock),
        subscribe_decoded(session, keys.current(vehicle), CurrentEstimate, on_current, lock=m.lock),
        subscribe_decoded(session, keys.setpoint(vehicle), Setpoint, on_setpoint, lock=m.lock),
    ]
