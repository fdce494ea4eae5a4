"""The controller's decisions (ControllerCore), without MAVLink or Zenoh."""

from __future__ import annotations

import math

import pytest

from protocol.messages import CurrentEstimate, Plan
from services.controller.core import ControllerCore, ControllerSettings


def plan(goal_id="g", seq=0, wps=((0.0, 0.0), (10.0, 0.0)), speed=1.0) -> Plan:
    return Plan(stamp=1.0, goal_id=goal_id, waypoints=wps, length=10.0, method="field", speed=speed,
                seq=seq)


def est(v, t=1.0) -> CurrentEstimate:
    # an exactly known current (sigma 0): no slow-down for uncertainty
    # (tests/unit/services/controller/test_core_semantics.py)
    return CurrentEstimate(stamp=t, velocity=v, sigma=(0.0,) * len(v), samples=10)


@pytest.fixture
def core() -> ControllerCore:
    # the paper's water-relative vehicle: the compensation (eqs. 4-5) is what is sent
    c = ControllerCore(ControllerSettings(compensation=True, max_speed=2.0, semantics="water_relative"))
    c.on_estimator_presence(True)
    return c


def test_nothing_sent_before_a_plan_or_when_not_engaged(core):
    r = core.tick(1.0, (0.0, 0.0, 0.0), link_ok=True, engaged=True)
    assert r.command is None and not r.want_engaged
    core.on_plan(plan(), 1.0)
    r = core.tick(1.0, (0.0, 0.0, 0.0), link_ok=True, engaged=False)
    assert r.command is None and r.want_engaged


def test_compensated_setpoint_is_v_d_minus_v_cur(core):
    core.on_plan(plan(), 1.0)
    core.on_current(est((0.0, 0.5, 0.0)), 1.0)
    r = core.tick(1.0, (0.0, 0.0, 0.0), link_ok=True, engaged=True)
    sp = r.setpoint
    assert sp is not None and sp.goal_id == "g" and sp.compensation
    assert sp.v_desired == pytest.approx((1.0, 0.0))
    assert sp.v_current == pytest.approx((0.0, 0.5))
    assert sp.v_plan == pytest.approx((1.0, -0.5))  # eqs. (4)-(5)
    assert r.command == pytest.approx((1.0, -0.5, 0.0))


def test_default_vehicle_is_over_ground_and_gets_s_v_d():
    c = ControllerCore(ControllerSettings())
    assert c.s.semantics == "over_ground" and c.cross_gain == (3.0, 1.0)
    c.on_estimator_presence(True)
    c.on_plan(plan(), 1.0)
    c.on_current(est((0.0, 0.5, 0.0)), 1.0)
    r = c.tick(1.0, (0.0, 0.0, 0.0), link_ok=True, engaged=True)
    # on the path: the over-ground v_d itself (the autopilot absorbs the current), v_plan recorded
    assert r.command == pytest.approx((1.0, 0.0, 0.0)) and r.setpoint.semantics == "over_ground"
    assert r.setpoint.v_plan == pytest.approx((1.0, -0.5))
    # 0.1 m off the path: the carrot's turn plus the cross-track feedback 3 /s * 0.1 m back
    c.on_current(est((0.0, 0.5, 0.0), 1.1), 1.1)  # fresh: no slow-down for its age
    r = c.tick(1.1, (1.0, 0.1, 0.0), link_ok=True, engaged=True)
    n = math.hypot(0.8, 0.1)
    assert r.command == pytest.approx((0.8 / n, -0.1 / n - 0.3, 0.0), abs=1e-9)


def test_bnnp_baseline_sends_v_d():
    c = ControllerCore(ControllerSettings(compensation=False))
    c.on_estimator_presence(True)
    c.on_plan(plan(), 1.0)
    c.on_current(est((0.0, 0.5, 0.0)), 1.0)
    r = c.tick(1.0, (0.0, 0.0, 0.0), link_ok=True, engaged=True)
    assert r.command == pytest.approx((1.0, 0.0, 0.0)) and not r.setpoint.compensation


def test_duplicate_plan_is_not_readopted(core):
    assert core.on_plan(plan(seq=0), 1.0)
    assert not core.on_plan(plan(seq=0), 2.0)
    assert core.on_plan(plan(seq=1), 2.0)


def test_arrival_holds_and_leaves_the_ending_to_the_planner(core):
    core.on_plan(plan(wps=((0.0, 0.0), (1.0, 0.0))), 1.0)
    r = core.tick(1.0, (0.9, 0.0, 0.0), link_ok=True, engaged=True)
    # the planner ends the goal from the same nav (one decider, one goal_reached): not the controller
    assert r.notes == () and core.arrived == ("g", pytest.approx(0.1)) and core.follower is None
    r = core.tick(1.05, (0.95, 0.0, 0.0), link_ok=True, engaged=True)
    assert [n.kind for n in r.notes] == [] and r.command is not None  # holding at the goal
    assert not core.on_plan(plan(wps=((0.0, 0.0), (1.0, 0.0))), 1.1)  # re-sent plan ignored


def test_stale_then_missing_estimate(core):
    core.on_plan(plan(), 0.0)
    core.on_current(est((0.3, 0.0, 0.0)), 0.0)
    r = core.tick(1.0, (0.0, 0.0, 0.0), True, True)
    assert r.setpoint.v_current == pytest.approx((0.3, 0.0))
    r = core.tick(3.0, (0.0, 0.0, 0.0), True, True)  # 3 s old: warning, keep it
    assert [n.kind for n in r.notes] == ["warning"]
    assert r.setpoint.v_current == pytest.approx((0.3, 0.0))
    r = core.tick(11.0, (0.0, 0.0, 0.0), True, True)  # beyond the hold: zero current
    assert [n.kind for n in r.notes] == ["failsafe"]
    assert r.setpoint.v_current == (0.0, 0.0)
    core.on_current(est((0.3, 0.0, 0.0), t=11.5), 11.5)
    r = core.tick(11.6, (0.0, 0.0, 0.0), True, True)
    assert r.setpoint.v_current == pytest.approx((0.3, 0.0))


def test_estimator_gone_is_stale_at_once(core):
    core.on_plan(plan(), 0.0)
    core.on_current(est((0.3, 0.0, 0.0)), 0.0)
    core.on_estimator_presence(False)
    r = core.tick(0.5, (0.0, 0.0, 0.0), True, True)
    assert [n.kind for n in r.notes] == ["warning"] and "gone" in r.notes[0].message


def test_no_failsafe_before_the_vehicle_was_ever_seen(core):
    r = core.tick(0.0, (0.0, 0.0, 0.0), link_ok=False, engaged=False)
    assert r.command is None and r.notes == ()


def test_link_loss_stops_sending_and_reports_once(core):
    core.on_plan(plan(), 0.0)
    core.tick(0.0, (0.0, 0.0, 0.0), link_ok=True, engaged=True)
    r = core.tick(0.0, (0.0, 0.0, 0.0), link_ok=False, engaged=True)
    assert r.command is None and [n.kind for n in r.notes] == ["failsafe"]
    r = core.tick(0.1, (0.0, 0.0, 0.0), link_ok=False, engaged=True)
    assert r.command is None and r.notes == ()
    r = core.tick(0.2, (0.0, 0.0, 0.0), link_ok=True, engaged=True)
    assert r.command is not None and [n.message for n in r.notes] == ["vehicle link back"]


def test_saturation_never_nan(core):
    core.on_plan(plan(speed=1.5), 0.0)
    core.on_current(est((-1.5, 0.0, 0.0)), 0.0)
    r = core.tick(0.0, (0.0, 0.0, 0.0), True, True)
    assert all(math.isfinite(x) for x in r.command)
    assert math.hypot(*r.command) <= 2.0 + 1e-9 and r.setpoint.saturated


def test_a_stop_plan_ends_following_and_holds_there(core):
    core.on_plan(plan(), 0.0)
    core.tick(0.0, (0.0, 0.0, 0.0), True, True)
    stop = Plan(stamp=2.0, goal_id="g", waypoints=((3.0, 0.0),), length=0.0, method="field", speed=1.0,
                seq=1, reason="stop")
    assert core.on_plan(stop, 2.0) and core.follower is None and core.hold_point == (3.0, 0.0)
    assert not core.on_plan(stop, 3.0)  # a re-sent stop changes nothing
    r = core.tick(2.1, (2.0, 0.0, 0.0), True, True)
    assert r.setpoint.goal_id is None and r.command[0] > 0  # back to the hold point, no goal
    assert all(n.kind != "goal_reached" for n in r.notes)


def posvel_core(**kw) -> ControllerCore:
    c = ControllerCore(ControllerSettings(setpoint="position_velocity", **kw))
    c.on_estimator_presence(True)
    return c


def test_position_velocity_sends_the_paths_nearest_point_with_the_velocity_as_feed_forward():
    c = posvel_core()
    assert c.s.setpoint_kind == "position_velocity" and c.cross_gain == (3.0, 1.0)
    c.on_plan(plan(), 1.0)
    c.on_current(est((0.0, 0.5, 0.0)), 1.0)
    r = c.tick(1.0, (2.0, 0.3, 1.5), link_ok=True, engaged=True)
    # the progress point (2, 0) at the depth held when sending began; the velocity as in velocity
    # mode (s v_d over ground); the Setpoint keeps v_d, v_cur and v_plan
    assert r.position == pytest.approx((2.0, 0.0, 1.5))
    v_only = ControllerCore(ControllerSettings())
    v_only.on_estimator_presence(True)
    v_only.on_plan(plan(), 1.0)
    v_only.on_current(est((0.0, 0.5, 0.0)), 1.0)
    ref = v_only.tick(1.0, (2.0, 0.3, 1.5), link_ok=True, engaged=True)
    assert ref.position is None and r.command == pytest.approx(ref.command)
    assert r.setpoint.v_desired == pytest.approx(ref.setpoint.v_desired)
    assert r.setpoint.v_current == pytest.approx((0.0, 0.5)) and r.setpoint.v_plan == pytest.approx(
        ref.setpoint.v_plan)
    # further along and deeper: the position follows the path, the 2D depth stays latched
    r2 = c.tick(1.05, (3.2, -0.2, 1.9), link_ok=True, engaged=True)
    assert r2.position == pytest.approx((3.2, 0.0, 1.5))


def test_position_velocity_sends_only_the_velocity_along_the_path_while_the_position_is_stale():
    """A position older than STALE_POSITION (the telemetry stalled): the velocity sent is v_d's component
    along the path at the progress point (its cross-track correction was for where the vehicle was);
    the Setpoint still records v_d, v_cur and v_plan; a fresh position sends the whole law again."""
    from services.controller.core import STALE_POSITION

    c = posvel_core()
    c.on_plan(plan(), 1.0)  # along +x
    c.on_current(est((0.0, 0.0, 0.0)), 1.0)
    fresh = c.tick(1.0, (2.0, 0.3, 1.5), link_ok=True, engaged=True, position_age=0.05)
    assert fresh.command[1] < -0.1  # back towards the path (y = 0)
    stale = c.tick(1.05, (2.0, 0.3, 1.5), link_ok=True, engaged=True, position_age=STALE_POSITION + 0.1)
    assert stale.position == pytest.approx(fresh.position)
    assert stale.command[0] == pytest.approx(fresh.command[0]) and stale.command[1:] == (0.0, 0.0)
    assert stale.setpoint.v_desired == pytest.approx(fresh.setpoint.v_desired)
    assert stale.setpoint.v_sent == pytest.approx((fresh.command[0], 0.0))
    again = c.tick(1.1, (2.0, 0.3, 1.5), link_ok=True, engaged=True, position_age=0.0)
    assert again.command == pytest.approx(fresh.command)
    # velocity setpoints are not changed by the age (no position target pulls the vehicle back)
    v_only = ControllerCore(ControllerSettings())
    v_only.on_estimator_presence(True)
    v_only.on_plan(plan(), 1.0)
    v_only.on_current(est((0.0, 0.0, 0.0)), 1.0)
    r = v_only.tick(1.0, (2.0, 0.3, 1.5), link_ok=True, engaged=True, position_age=1.0)
    assert r.command == pytest.approx(fresh.command)


def test_position_velocity_holds_at_the_goal_point_and_relatches_the_depth_after_a_pause():
    c = posvel_core()
    c.on_plan(plan(), 1.0)
    r = c.tick(1.0, (9.9, 0.1, 2.0), link_ok=True, engaged=True)  # within the tolerance: arrived
    assert c.arrived is not None and r.position == pytest.approx((10.0, 0.0, 2.0))
    r = c.tick(1.05, (10.1, -0.1, 2.0), link_ok=True, engaged=True)  # holding: the goal point
    assert r.position == pytest.approx((10.0, 0.0, 2.0))
    assert c.tick(1.1, (10.1, -0.1, 2.0), link_ok=True, engaged=False).command is None
    # a 3D plan's target depth is the path's
    c3 = posvel_core()
    c3.on_plan(plan(goal_id="g3", wps=((0.0, 0.0, 1.0), (10.0, 0.0, 3.0))), 1.0)
    r3 = c3.tick(1.0, (5.0, 0.0, 1.0), link_ok=True, engaged=True)
    assert r3.position[2] == pytest.approx(2.0, abs=0.05)


def test_a_2d_plan_is_flown_at_the_set_depth_in_both_setpoint_kinds():
    """``depth`` (the launcher's ``--depth`` for ArduSub, which re-zeroes its depth whenever it reads
    above zero at the surface): position targets hold it; velocity setpoints close vz on it by the
    vertical cross-track gain, at most cross_max; the horizontal command is unchanged; a 3D plan's
    depth is its path's, and a vehicle at the depth gets vz = 0."""
    c = posvel_core(depth=2.0)
    c.on_plan(plan(), 1.0)
    c.on_current(est((0.0, 0.0, 0.0)), 1.0)
    r = c.tick(1.0, (2.0, 0.3, 0.05), link_ok=True, engaged=True)  # at the surface, where it booted
    assert r.position == pytest.approx((2.0, 0.0, 2.0)) and r.command[2] == 0.0
    ref = ControllerCore(ControllerSettings())
    ref.on_estimator_presence(True)
    ref.on_plan(plan(), 1.0)
    ref.on_current(est((0.0, 0.0, 0.0)), 1.0)
    r0 = ref.tick(1.0, (2.0, 0.3, 0.05), link_ok=True, engaged=True)
    v = ControllerCore(ControllerSettings(depth=2.0))
    v.on_estimator_presence(True)
    v.on_plan(plan(), 1.0)
    v.on_current(est((0.0, 0.0, 0.0)), 1.0)
    r1 = v.tick(1.0, (2.0, 0.3, 0.05), link_ok=True, engaged=True)
    assert r1.position is None and r1.command[:2] == pytest.approx(r0.command[:2]) and r0.command[2] == 0.0
    assert r1.command[2] == pytest.approx(1.0)  # 1.95 m too shallow x 1 /s, at most cross_max 1 m/s
    assert v.tick(1.05, (2.1, 0.3, 1.8), link_ok=True, engaged=True).command[2] == pytest.approx(0.2)
    assert v.tick(1.1, (2.2, 0.3, 2.0), link_ok=True, engaged=True).command[2] == pytest.approx(0.0)
    assert v.tick(1.15, (2.3, 0.3, 2.3), link_ok=True, engaged=True).command[2] == pytest.approx(-0.3)
    v3 = ControllerCore(ControllerSettings(depth=2.0))
    v3.on_estimator_presence(True)
    v3.on_plan(plan(goal_id="g3", wps=((0.0, 0.0, 1.0), (10.0, 0.0, 1.0))), 1.0)
    v3.on_current(est((0.0, 0.0, 0.0)), 1.0)
    r3 = v3.tick(1.0, (5.0, 0.0, 1.0), link_ok=True, engaged=True)
    assert r3.command[2] == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match="depth"):
        ControllerSettings(depth=-1.0)
    with pytest.raises(ValueError, match="depth"):
        ControllerSettings(depth=float("nan"))


def test_position_velocity_sends_velocity_only_while_the_current_is_too_strong():
    c = posvel_core(max_speed=0.3)
    c.on_plan(plan(), 1.0)
    c.on_current(est((0.0, 0.5, 0.0)), 1.0)  # across the path, stronger than the vehicle
    r = c.tick(1.0, (2.0, 0.0, 1.0), link_ok=True, engaged=True)
    assert not r.setpoint.feasible and r.command == (0.0, 0.0, 0.0)
    assert r.position is None  # hold: the autopilot is not pulled back to the path


def test_position_velocity_keeps_the_authority_rules():
    c = posvel_core()
    c.on_plan(plan(), 1.0)
    assert c.tick(1.0, (0.0, 0.0, 0.0), link_ok=True, engaged=True).position is not None
    r = c.tick(1.05, (0.0, 0.0, 0.0), link_ok=True, engaged=False, mode="MANUAL", armed=True)
    assert any(n.kind == "override" for n in r.notes) and r.command is None and r.position is None
    # the pilot's own GUIDED later is theirs: nothing is sent, no position target either
    r = c.tick(1.1, (0.0, 0.0, 0.0), link_ok=True, engaged=True, mode="GUIDED", armed=True)
    assert r.command is None and r.position is None and not r.want_engaged


@pytest.mark.parametrize("kw, words", [
    ({"setpoint": "position"}, "setpoint must be one of velocity, position_velocity"),
    ({"setpoint": "position_velocity", "semantics": "water_relative"}, "needs an over_ground vehicle"),
])
def test_setpoint_setting_is_checked(kw, words):
    with pytest.raises(ValueError, match=words):
        ControllerSettings(**kw)
