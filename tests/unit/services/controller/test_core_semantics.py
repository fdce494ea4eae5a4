"""The vehicle's velocity semantics (over ground / through the water) and the current's
feasibility, with literal numbers: what the controller sends, what the Setpoint records and
the failsafe events when the current is too strong."""

from __future__ import annotations

import math

import pytest

from protocol import codec
from protocol.errors import ProtocolError
from protocol.messages import CurrentEstimate, Plan, Setpoint
from services.controller.compensation import CompensationError, best_reachable, feasibility
from services.controller.core import ControllerCore, ControllerSettings


def plan(goal_id="g", seq=0, wps=((0.0, 0.0), (10.0, 0.0)), speed=1.0) -> Plan:
    return Plan(stamp=1.0, goal_id=goal_id, waypoints=wps, length=10.0, method="field", speed=speed,
                seq=seq)


def est(v, t=1.0) -> CurrentEstimate:
    return CurrentEstimate(stamp=t, velocity=v, sigma=(0.0,) * len(v), samples=10)


def core(**kw) -> ControllerCore:
    c = ControllerCore(ControllerSettings(max_speed=2.0, **kw))
    c.on_estimator_presence(True)
    c.on_plan(plan(), 1.0)
    return c


def tick(c: ControllerCore, v_cur, t=1.0):
    c.on_current(est(v_cur, t), t)
    return c.tick(t, (0.0, 0.0, 0.0), link_ok=True, engaged=True)


# ------------------------------------------------------------------ the pure feasibility law
def test_feasibility_splits_the_current_along_and_across_the_path():
    f = feasibility((1.0, 0.0), (-0.5, 1.2), max_speed=2.0)
    assert f.feasible and f.along == pytest.approx(-0.5) and f.cross == pytest.approx(1.2)
    assert f.scale == 1.0  # |(1, 0) - (-0.5, 1.2)| = sqrt(2.25 + 1.44) = 1.92 <= 2


def test_cross_current_faster_than_the_vehicle_is_infeasible():
    f = feasibility((1.0, 0.0), (0.0, 2.3), max_speed=2.0)  # 2.3 m/s across, 2 m/s vehicle
    assert not f.feasible and f.cross == pytest.approx(2.3) and f.along == 0.0 and f.scale == 0.0


def test_head_current_stronger_than_the_vehicle_is_infeasible():
    f = feasibility((1.0, 0.0), (-2.5, 0.0), max_speed=2.0)
    assert not f.feasible and f.along == pytest.approx(-2.5) and f.cross == 0.0
    # 1.2 across leaves sqrt(4 - 1.44) = 1.6 along: a 1.5 head current still leaves 0.1 m/s
    f = feasibility((1.0, 0.0), (-1.5, 1.2), max_speed=2.0)
    assert f.feasible and f.scale == pytest.approx(0.1)


def test_over_ground_scale_slows_down_to_what_is_reachable():
    # v_d = 2 m/s along x against a 1 m/s head current with 2 m/s through the water: 1 m/s over ground
    f = feasibility((2.0, 0.0), (-1.0, 0.0), max_speed=2.0)
    assert f.feasible and f.scale == pytest.approx(0.5)


def test_holding_is_feasible_iff_the_current_is_slower_than_the_vehicle():
    assert feasibility((0.0, 0.0), (1.9, 0.0), max_speed=2.0).feasible
    assert not feasibility((0.0, 0.0), (2.1, 0.0), max_speed=2.0).feasible


def test_margin_is_a_hysteresis_band():
    assert feasibility((1.0, 0.0), (0.0, 1.95), max_speed=2.0).feasible
    assert not feasibility((1.0, 0.0), (0.0, 1.95), max_speed=2.0, margin=0.05).feasible


def test_best_reachable_heads_along_the_path_at_full_speed():
    w, g = best_reachable((1.0, 0.0), (0.0, 2.3), max_speed=2.0)
    assert w == (2.0, 0.0) and g == (2.0, 2.3)


@pytest.mark.parametrize("bad", [{"max_speed": 0.0}, {"max_speed": math.nan}, {"margin": 1.0}])
def test_feasibility_refuses_bad_input(bad):
    kw = {"max_speed": 2.0, **bad}
    with pytest.raises(CompensationError):
        feasibility((1.0, 0.0), (0.0, 0.0), **kw)


def test_feasibility_refuses_mismatched_vectors():
    with pytest.raises(CompensationError, match="components"):
        feasibility((1.0, 0.0), (0.0, 0.0, 0.0), max_speed=2.0)


# ------------------------------------------------------------------ what the controller sends
def test_water_relative_sends_v_plan():
    r = tick(core(semantics="water_relative"), (0.0, 0.5, 0.0))
    sp = r.setpoint
    assert sp.v_plan == pytest.approx((1.0, -0.5)) and sp.v_sent == pytest.approx((1.0, -0.5))
    assert sp.semantics == "water_relative" and sp.feasible
    assert r.command == pytest.approx((1.0, -0.5, 0.0))


def test_over_ground_sends_v_d_and_records_the_papers_v_plan():
    r = tick(core(semantics="over_ground"), (0.0, 0.5, 0.0))
    sp = r.setpoint
    assert sp.v_sent == pytest.approx((1.0, 0.0)) and r.command == pytest.approx((1.0, 0.0, 0.0))
    assert sp.v_plan == pytest.approx((1.0, -0.5))  # v_d - v_cur: what the autopilot must make good
    assert sp.semantics == "over_ground" and sp.feasible and not sp.saturated


def test_over_ground_scales_v_d_down_when_the_vehicle_is_too_slow():
    c = ControllerCore(ControllerSettings(max_speed=2.0, semantics="over_ground"))
    c.on_estimator_presence(True)
    c.on_plan(plan(speed=2.0, wps=((0.0, 0.0), (100.0, 0.0))), 1.0)
    r = tick(c, (-1.0, 0.0, 0.0))
    assert r.command == pytest.approx((1.0, 0.0, 0.0)) and r.setpoint.saturated  # |1 - (-1)| = 2


def test_bnnp_sends_v_d_whatever_the_semantics():
    for sem in ("over_ground", "water_relative"):
        r = tick(core(semantics=sem, compensation=False), (0.0, 0.5, 0.0))
        assert r.command == pytest.approx((1.0, 0.0, 0.0))
        assert r.setpoint.v_plan == pytest.approx((1.0, -0.5)) and not r.setpoint.compensation


def failsafes(r):
    return [n for n in r.notes if n.kind == "failsafe"]


@pytest.mark.parametrize("sem, held", [("over_ground", (0.0, 0.0, 0.0)),
                                       ("water_relative", (0.0, -2.0, 0.0))])
def test_too_strong_a_cross_current_raises_one_failsafe_and_holds(sem, held):
    c = core(semantics=sem)  # default --infeasible hold
    r = tick(c, (0.0, 2.3, 0.0))  # 2.3 m/s across the path, a 2 m/s vehicle
    (fs,) = failsafes(r)
    assert fs.level == "error" and "2.30" in fs.message and "max speed through the water 2" in fs.message
    assert fs.data["cross"] == pytest.approx(2.3) and fs.data["along"] == 0.0
    assert fs.data["max_speed"] == 2.0 and fs.data["action"] == "hold"
    assert r.command == pytest.approx(held) and not r.setpoint.feasible
    r = tick(c, (0.0, 2.3, 0.0), t=1.05)
    assert failsafes(r) == [] and not r.setpoint.feasible  # one event, not one per tick
    # within the hysteresis band: still infeasible; below it: one clear event
    assert failsafes(tick(c, (0.0, 1.95, 0.0), t=1.1)) == []
    r = tick(c, (0.0, 0.5, 0.0), t=1.2)
    (back,) = failsafes(r)
    assert back.level == "info" and "feasible again" in back.message and r.setpoint.feasible


def test_continue_goes_full_speed_along_the_path():
    r = tick(core(semantics="water_relative", infeasible="continue"), (0.0, 2.3, 0.0))
    assert r.command == pytest.approx((2.0, 0.0, 0.0)) and "continuing" in failsafes(r)[0].message
    r = tick(core(semantics="over_ground", infeasible="continue"), (0.0, 2.3, 0.0))
    assert r.command == pytest.approx((2.0, 2.3, 0.0))  # over ground: 2 m/s along + the current


def test_abort_holds_for_the_rest_of_the_goal():
    c = core(semantics="over_ground", infeasible="abort")
    r = tick(c, (0.0, 2.3, 0.0))
    assert "aborted" in failsafes(r)[0].message and r.command == pytest.approx((0.0, 0.0, 0.0))
    r = tick(c, (0.0, 0.1, 0.0), t=1.5)  # feasible again, but the goal stays aborted
    assert r.command == pytest.approx((0.0, 0.0, 0.0))
    c.on_plan(plan(seq=1), 1.6)  # a re-plan of the same goal (e.g. deviation): still held
    assert tick(c, (0.0, 0.1, 0.0), t=1.7).command == pytest.approx((0.0, 0.0, 0.0))
    c.on_plan(plan(goal_id="g2"), 2.0)  # a new goal flies again
    r = tick(c, (0.0, 0.1, 0.0), t=2.0)
    assert r.command == pytest.approx((1.0, 0.0, 0.0))


def test_settings_refuse_unknown_semantics_and_actions():
    with pytest.raises(ValueError, match="semantics"):
        ControllerSettings(semantics="ground")
    with pytest.raises(ValueError, match="infeasible"):
        ControllerSettings(infeasible="panic")


# ------------------------------------------------------------------ the Setpoint message
def test_old_setpoint_reads_with_defaults_and_new_fields_round_trip():
    old = Setpoint(stamp=1.0, goal_id=None, v_desired=(1.0, 0.0), v_current=(0.0, 0.0), v_plan=(1.0, 0.0))
    assert old.v_sent == (1.0, 0.0) and old.semantics == "water_relative" and old.feasible
    new = Setpoint(stamp=1.0, goal_id="g", v_desired=(1.0, 0.0), v_current=(0.0, 0.5),
                   v_plan=(1.0, -0.5), v_sent=(1.0, 0.0), semantics="over_ground", feasible=False)
    assert codec.decode(Setpoint, codec.encode(new)) == new


@pytest.mark.parametrize("bad", [{"semantics": "ground"}, {"v_sent": (1.0, 0.0, 0.0)},
                                 {"feasible": 1}])
def test_setpoint_refuses_bad_fields(bad):
    kw = {"stamp": 1.0, "goal_id": None, "v_desired": (1.0, 0.0), "v_current": (0.0, 0.0),
          "v_plan": (1.0, 0.0), **bad}
    with pytest.raises(ProtocolError):
        Setpoint(**kw)


# ------------------------------------------------------------------ an uncertain or unknown current
def test_slows_down_in_proportion_to_the_uncertainty():
    c = ControllerCore(ControllerSettings(max_speed=2.0, semantics="over_ground"))  # k = 1, 0.05 m/s/s
    c.on_estimator_presence(True)
    c.on_plan(plan(wps=((0.0, 0.0), (100.0, 0.0))), 0.0)
    c.on_current(CurrentEstimate(stamp=0.0, velocity=(0.0, 0.0), sigma=(0.3, 0.4), samples=5), 0.0)
    r = c.tick(0.0, (0.0, 0.0, 0.0), link_ok=True, engaged=True)
    assert r.command == pytest.approx((0.55, 0.0, 0.0))  # 1 m/s * (1 - (0.5 - 0.05) / 1)
    r = c.tick(2.0, (0.0, 0.0, 0.0), link_ok=True, engaged=True)  # 2 s old: sigma 0.5 + 0.1
    assert r.command == pytest.approx((0.45, 0.0, 0.0))
    c.on_current(CurrentEstimate(stamp=2.0, velocity=(0.0, 0.0), sigma=(0.63, 0.84), samples=9), 2.0)
    r = c.tick(2.0, (0.0, 0.0, 0.0), link_ok=True, engaged=True)  # sigma - floor 1 m/s >= the speed
    assert r.command == pytest.approx((0.0, 0.0, 0.0))
    off = ControllerCore(ControllerSettings(max_speed=2.0, uncertainty_gain=0.0))
    off.on_estimator_presence(True)
    off.on_plan(plan(wps=((0.0, 0.0), (100.0, 0.0))), 0.0)
    off.on_current(CurrentEstimate(stamp=0.0, velocity=(0.0, 0.0), sigma=(0.3, 0.4), samples=5), 0.0)
    assert off.tick(0.0, (0.0, 0.0, 0.0), True, True).command == pytest.approx((1.0, 0.0, 0.0))


def test_a_settled_estimate_does_not_slow_a_slow_survey():
    c = ControllerCore(ControllerSettings(semantics="over_ground"))
    c.on_estimator_presence(True)
    c.on_plan(plan(wps=((0.0, 0.0), (100.0, 0.0)), speed=0.1), 0.0)
    c.on_current(CurrentEstimate(stamp=0.0, velocity=(0.0, 0.0), sigma=(0.02, 0.02), samples=50), 0.0)
    assert c.tick(0.1, (0.0, 0.0, 0.0), True, True).command == pytest.approx((0.1, 0.0, 0.0))
    # the estimate stops: 1 s later sigma is 0.0283 + 0.05, 0.0283 over the floor: 28 % slower
    assert c.tick(1.0, (0.0, 0.0, 0.0), True, True).command[0] == pytest.approx(0.1 * (1 - 0.28284), abs=1e-5)


def test_the_thrust_models_bias_costs_no_speed():
    """sigma 0.5 of which 0.4 x 0.3 is the thrust model's systematic part (model_sigma): slowing
    down does not reduce a bias, so only the filter's own 0.1 (over the 0.05 floor) slows the plan."""
    c = ControllerCore(ControllerSettings(max_speed=2.0, semantics="over_ground"))
    c.on_estimator_presence(True)
    c.on_plan(plan(wps=((0.0, 0.0), (100.0, 0.0))), 0.0)
    e = CurrentEstimate(stamp=0.0, velocity=(0.0, 0.0), sigma=(0.3, 0.4), model_sigma=(0.24, 0.32), samples=5)
    assert e.filter_sigma == pytest.approx((0.18, 0.24))
    c.on_current(e, 0.0)
    r = c.tick(0.0, (0.0, 0.0, 0.0), link_ok=True, engaged=True)
    assert r.command == pytest.approx((0.75, 0.0, 0.0))  # 1 m/s * (1 - (0.3 - 0.05) / 1)


def test_holds_while_the_current_is_unknown_then_resumes():
    c = core(semantics="over_ground")  # current_hold 10 s
    c.on_current(est((0.3, 0.0, 0.0), t=0.0), 0.0)
    r = c.tick(11.0, (2.0, 0.0, 0.0), link_ok=True, engaged=True)  # beyond the hold: unknown
    (fs,) = [n for n in r.notes if n.kind == "failsafe"]
    assert "holding position" in fs.message and r.setpoint.v_current == (0.0, 0.0)
    assert r.command == pytest.approx((0.0, 0.0, 0.0))  # at the hold point
    r = c.tick(11.5, (3.0, 0.0, 0.0), link_ok=True, engaged=True)  # pushed 1 m on: back to (2, 0)
    assert r.command[0] < 0.0 and r.setpoint.goal_id == "g"
    c.on_current(est((0.3, 0.0, 0.0), t=12.0), 12.0)
    r = c.tick(12.0, (3.0, 0.0, 0.0), link_ok=True, engaged=True)  # known again: the plan resumes
    assert r.command == pytest.approx((1.0, 0.0, 0.0))


# ------------------------------------------------------------------ heading
def _plan_heading(heading):
    return Plan(stamp=1.0, goal_id="h", waypoints=((0.0, 0.0), (0.0, 10.0)), length=10.0, method="field",
                speed=1.0, heading=heading)


def test_a_goal_heading_is_commanded_on_the_way_and_kept_while_holding_at_the_goal():
    c = core(semantics="over_ground")
    c.on_plan(_plan_heading(-90.0), 0.0)  # given as -90: west, 270 deg
    r = c.tick(0.0, (0.0, 0.0, 0.0), link_ok=True, engaged=True)
    assert r.heading == 270.0 and r.setpoint.heading == 270.0
    r = c.tick(1.0, (0.0, 10.0, 0.0), link_ok=True, engaged=True)  # arrived
    assert c.follower is None and c.arrived is not None and r.heading == 270.0
    assert c.tick(2.0, (0.0, 10.0, 0.0), True, True).heading == 270.0  # holding there


def test_free_heading_leaves_it_to_the_vehicle_and_path_faces_along_v_d():
    free = core(semantics="over_ground")
    free.on_plan(_plan_heading(None), 0.0)
    assert free.tick(0.0, (0.0, 0.0, 0.0), True, True).heading is None
    path = ControllerCore(ControllerSettings(semantics="over_ground", heading="path"))
    path.on_estimator_presence(True)
    path.on_current(est((0.0, 0.0, 0.0), t=0.0), 0.0)
    path.on_plan(_plan_heading(None), 0.0)
    assert path.tick(0.0, (0.0, 0.0, 0.0), True, True).heading == pytest.approx(90.0)  # east
    with pytest.raises(ValueError, match="heading"):
        ControllerSettings(heading="north")
    with pytest.raises(ProtocolError, match="heading"):
        _plan_heading(400.0)


def test_a_slow_plan_shortens_the_carrot_and_the_goal_ramp():
    c = ControllerCore(ControllerSettings())  # lookahead 0.8 m, tolerance 0.25 m, slowdown 2 s
    assert [c.lookahead(v) for v in (2.0, 1.0, 0.5, 0.1)] == pytest.approx([0.8, 0.8, 0.4, 0.2])
    assert [c.slowdown_radius(v) for v in (2.0, 1.0, 0.5, 0.1)] == pytest.approx([4.0, 2.0, 1.0, 0.5])
    c.on_plan(plan(speed=0.1), 0.0)
    assert (c.follower.lookahead, c.follower.slowdown_radius) == pytest.approx((0.2, 0.5))
