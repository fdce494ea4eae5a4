"""Sans-IO checks of the fault reactions the SITL fault tests rely on (exact values)."""

from __future__ import annotations

import math

from protocol.messages import Plan
from services.controller.core import ControllerCore, ControllerSettings


def plan(stamp: float, seq: int = 0) -> Plan:
    return Plan(stamp=stamp, goal_id="g", waypoints=((0.0, 0.0), (1.0, 0.0)), length=1.0,
                method="field", speed=1.0, seq=seq)


def arrived_core() -> ControllerCore:
    c = ControllerCore(ControllerSettings())
    c.on_estimator_presence(True)
    assert c.on_plan(plan(1.0), 1.0)
    r = c.tick(2.0, (0.95, 0.0, 0.0), link_ok=True, engaged=True)
    assert [n.kind for n in r.notes] == ["goal_reached"]
    return c


def test_plan_resent_by_the_same_planner_after_arrival_is_ignored_quietly():
    c = arrived_core()
    assert not c.on_plan(plan(1.0), 2.5)
    assert c.reached_again(plan(1.0)) is None  # made before the arrival


def test_plan_from_a_restarted_planner_for_a_reached_goal_is_confirmed_once():
    c = arrived_core()
    p = plan(10.0)  # re-adopted from the state file after the arrival
    assert not c.on_plan(p, 10.1)
    note = c.reached_again(p)
    assert note is not None and note.kind == "goal_reached" and note.goal_id == "g"
    assert note.data == {"again": True}
    assert c.reached_again(p) is None  # its re-sends are not answered again
    assert c.reached_again(plan(20.0, seq=1)) is not None  # a later restart is


def test_link_lost_sends_nothing_and_never_nan():
    c = ControllerCore(ControllerSettings())
    c.on_plan(plan(1.0), 1.0)
    assert c.tick(1.0, (0.0, 0.0, 0.0), link_ok=True, engaged=True).command is not None
    r = c.tick(5.0, (0.0, 0.0, 0.0), link_ok=False, engaged=True)
    assert r.command is None and r.setpoint is None and r.want_engaged
    assert [n.kind for n in r.notes] == ["failsafe"]
    r = c.tick(6.0, (0.0, 0.0, 0.0), link_ok=True, engaged=True)
    assert r.setpoint is not None
    assert all(math.isfinite(x) for x in r.setpoint.v_plan + r.setpoint.v_current)
