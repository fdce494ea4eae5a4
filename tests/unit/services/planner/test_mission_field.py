"""MissionPlanner with a CurrentField (services/planner/mission.py, "A current field"): a time goal planned in
a jet's field beats the uniform-estimate plan along the true current; refusals change nothing; a new field
and an expired one are reconsidered by the estimate's rules (threshold, rate cap, no flip)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench.bench_time_field import polyline_time
from protocol.messages import CurrentEstimate, CurrentField, Goal, NavState, Notice, Plan
from services.planner.costs import field_on_grid
from services.planner.mission import MissionPlanner, PlannerSettings
from services.planner.result import PlanningError

N = 60  # the map: N x N cells of 1 m, free
PEAK, WIDTH = 0.9, 6.0  # the jet along -x across the diagonal, at y = N / 2 [m/s, m]


def jet(x: float, y: float) -> tuple[float, float]:
    return -PEAK * math.exp(-(((y - N / 2.0) / WIDTH) ** 2)), 0.0


def jet_field(fid: str = "jet", stamp: float = 100.0, scale: float = 1.0, **kw) -> CurrentField:
    """The jet on its own grid: 2 m nodes from (-1, -1) m, covering the map's cell centres."""
    xs = np.arange(-1.0, N + 1.0, 2.0)
    vals = np.array([[jet(x, y) for y in xs] for x in xs]) * scale
    return CurrentField.from_array(vals, stamp=stamp, id=fid, origin=(-1.0, -1.0), spacing=(2.0, 2.0),
                                   source="model", **kw)


def nav(x: float, y: float, t: float) -> NavState:
    return NavState(stamp=t, position=(x, y, 0.0), velocity=(0.0, 0.0, 0.0))


def plans(outs) -> list[Plan]:
    return [o for o in outs if isinstance(o, Plan)]


def notices(outs, kind: str = "current_field") -> list[Notice]:
    return [o for o in outs if isinstance(o, Notice) and o.kind == kind]


def planner(**kw) -> MissionPlanner:
    m = MissionPlanner(np.zeros((N, N), dtype=bool), PlannerSettings(**kw))
    m.handle_nav(nav(0.0, 0.0, 100.0), 100.0)
    m.handle_current(CurrentEstimate(stamp=100.0, velocity=(0.0, 0.0), sigma=(0.01, 0.01)), 100.0)
    return m


def goal(m: MissionPlanner, t: float = 100.0, cost: str = "time") -> Plan:
    return plans(m.handle_goal(Goal(stamp=t, position=(N - 1.0, N - 1.0), id="g", cost=cost), t))[0]


def test_a_time_plan_in_the_field_is_faster_along_the_true_jet_than_the_uniform_estimate_plan():
    uniform = goal(planner())  # the estimate at the vehicle: still water
    m = planner()
    ok = notices(m.handle_field(jet_field(), 100.0))
    assert len(ok) == 1 and ok[0].level == "info" and ok[0].data["accepted"] is True
    p = goal(m)
    assert p.cost == "time" and p.current_field == "jet" and uniform.current_field is None
    assert p.current == pytest.approx((0.0, 0.0), abs=1e-6)  # the field at the start, far from the jet
    t_uni = polyline_time(np.array(uniform.waypoints), jet, 1.0)
    t_fld = polyline_time(np.array(p.waypoints), jet, 1.0)
    assert t_fld < 0.85 * t_uni, (t_fld, t_uni)  # measured 98.3 s against 126.7 s
    assert p.waypoints != uniform.waypoints


def test_energy_goals_use_the_field_too_and_distance_goals_ignore_it():
    m = planner()
    m.handle_field(jet_field(), 100.0)
    assert goal(m, cost="energy").current_field == "jet"
    d = goal(m, cost="distance")
    assert d.current_field is None and d.current is None


@pytest.mark.parametrize("bad, needle", [
    (CurrentField.from_array(np.zeros((4, 4, 4, 3)), stamp=1.0, id="f3", origin=(0.0,) * 3,
                             spacing=(30.0,) * 3), "the field is 3D with 3 components, the map 2D"),
    (CurrentField.from_array(np.zeros((20, 40, 2)), stamp=1.0, id="short", origin=(0.0, 0.0),
                             spacing=(3.0, 3.0)), "does not cover the map: along axis 0"),
    (jet_field("old", valid_until=50.0), "expired at 50.000"),
])
def test_a_field_that_does_not_fit_is_refused_with_one_event_and_changes_nothing(bad, needle):
    m = planner()
    m.handle_field(jet_field(), 100.0)
    before = m.cfield
    outs = m.handle_field(bad, 100.0)
    assert len(outs) == 1 and outs[0].kind == "current_field" and outs[0].level == "warning"
    assert needle in outs[0].message and "keeps field jet" in outs[0].message
    assert outs[0].data["accepted"] is False and m.cfield is before


def test_a_georeferenced_map_refuses_a_field_until_it_is_placed():
    m = MissionPlanner(np.zeros((N, N), dtype=bool), PlannerSettings(origin_geo=(47.0, 8.0)))
    (n,) = m.handle_field(jet_field(), 100.0)
    assert n.level == "warning" and "EKF origin" in n.message and m.cfield is None


def test_resampling_is_exact_for_a_linear_field_and_the_same_field_resent_is_ignored():
    xs = np.arange(5) * 10.0
    lin = np.stack(np.meshgrid(0.01 * xs, -0.02 * xs, indexing="ij"), axis=-1)  # c = (0.01 x, -0.02 y)
    got = field_on_grid(lin, (0.0, 0.0), (10.0, 10.0), (7, 8), (3.0, 2.5), 5.0)
    cx, cy = np.meshgrid(3.0 + 5.0 * np.arange(7), 2.5 + 5.0 * np.arange(8), indexing="ij")
    assert np.allclose(got[..., 0], 0.01 * cx) and np.allclose(got[..., 1], -0.02 * cy)
    with pytest.raises(PlanningError, match="along axis 1"):
        field_on_grid(lin, (0.0, 0.0), (10.0, 10.0), (7, 9), (3.0, 2.5), 5.0)  # last centre at 42.5 m
    m = planner()
    assert m.handle_field(jet_field(), 100.0) and m.handle_field(jet_field(), 101.0) == []


def test_a_new_field_replans_under_the_rate_cap_and_near_equal_fields_never_flip():
    m = planner(current_interval=5.0, current_threshold=0.1, current_gain=0.02)
    first = goal(m)  # in the uniform estimate (still water)
    m.handle_nav(nav(0.0, 0.0, 102.0), 102.0)
    (p,) = plans(m.handle_field(jet_field(stamp=102.0), 102.0))  # much cheaper in the jet: adopted
    assert p.reason == "current" and p.seq == first.seq + 1 and p.current_field == "jet"
    m.handle_nav(nav(0.0, 0.0, 104.0), 104.0)
    outs = m.handle_field(jet_field("rev", stamp=104.0, scale=-1.0), 104.0)  # the jet reversed, 2 s later
    assert not plans(outs) and len(notices(outs)) == 1  # held back by the rate cap
    assert not plans(m.tick(106.0)) and m.active is not None and m.active.checked_field == ("jet", 102.0)
    m.handle_nav(nav(0.0, 0.0, 107.5), 107.5)
    (q,) = plans(m.tick(107.5))  # taken up once the interval has passed
    assert q.reason == "current" and q.current_field == "rev" and m.active.checked_field == ("rev", 104.0)
    # the same values under a new id: near-equal, no re-plan, and tick() stops asking
    m.handle_nav(nav(0.0, 0.0, 120.0), 120.0)
    assert not plans(m.handle_field(jet_field("rev-2", stamp=120.0, scale=-1.0), 120.0))
    assert m.active.checked_field == ("rev-2", 120.0) and not m.tick(121.0)
    # 5 % weaker (0.045 m/s at most from the one checked, under the 0.1 m/s threshold): no re-plan either
    assert not plans(m.handle_field(jet_field("rev-3", stamp=130.0, scale=-0.95), 130.0))
    # the estimate no longer moves a field plan
    assert not plans(m.handle_current(CurrentEstimate(stamp=140.0, velocity=(0.6, 0.6), sigma=(0.0, 0.0)),
                                      140.0))
    assert m.active.field_id == "rev"  # the plan in force is still the one solved in the reversed jet


def test_an_expired_field_falls_back_to_the_estimate_with_one_event():
    m = planner(current_interval=0.0, current_gain=-1.0)  # adopt any reconsidered plan
    m.handle_field(jet_field(valid_until=110.0), 100.0)
    assert goal(m).current_field == "jet"
    m.handle_nav(nav(0.0, 0.0, 111.0), 111.0)
    outs = m.tick(111.0)
    (n,) = notices(outs)
    assert n.level == "warning" and "expired" in n.message and m.cfield is None
    (p,) = plans(outs)
    assert p.reason == "current" and p.current_field is None and p.current == (0.0, 0.0)
    assert m.tick(112.0) == []


def uniform_field(c: tuple[float, float], fid: str = "u") -> CurrentField:
    return CurrentField.from_array(np.tile(np.asarray(c), (N + 2, N + 2, 1)), stamp=100.0, id=fid,
                                   origin=(-1.0, -1.0), spacing=(1.0, 1.0))


def test_with_field_bias_the_estimate_at_the_vehicle_corrects_the_field():
    est = CurrentEstimate(stamp=100.0, velocity=(0.0, 0.3), sigma=(0.01, 0.01))
    plain = planner()
    plain.handle_current(est, 100.0)
    plain.handle_field(uniform_field((0.3, 0.0)), 100.0)
    assert goal(plain).current == pytest.approx((0.3, 0.0), abs=1e-6)  # off: the field as sent
    m = planner(field_bias=True, current_interval=5.0, current_threshold=0.1, current_gain=-1.0)
    m.handle_current(est, 100.0)
    m.handle_field(uniform_field((0.3, 0.0)), 100.0)
    p = goal(m)  # bias = estimate - field at the vehicle = (-0.3, 0.3): the field becomes the estimate
    assert p.current_field == "u" and p.current == pytest.approx((0.0, 0.3), abs=1e-6)
    assert m.active is not None and m.active.checked_bias == pytest.approx((-0.3, 0.3))
    # the estimate moves 0.05 m/s: the bias too, under the threshold: nothing
    m.handle_nav(nav(0.0, 0.0, 106.0), 106.0)
    assert not plans(m.handle_current(CurrentEstimate(stamp=106.0, velocity=(0.05, 0.3), sigma=(0.01, 0.01)),
                                      106.0))
    # it moves 0.4 m/s: the bias is reconsidered like a changed estimate (and adopted: gain -1)
    (q,) = plans(m.handle_current(CurrentEstimate(stamp=106.1, velocity=(0.4, 0.3), sigma=(0.01, 0.01)),
                                  106.1))
    assert q.reason == "current" and q.current == pytest.approx((0.4, 0.3), abs=1e-6)
    assert m.active.checked_bias == pytest.approx((0.1, 0.3))


def test_a_field_re_sent_under_its_id_with_new_values_is_a_new_field():
    m = planner(current_interval=5.0, current_threshold=0.1, current_gain=0.02)
    m.handle_field(jet_field("fc", stamp=100.0), 100.0)
    first = goal(m)
    assert first.current_field == "fc"
    m.handle_nav(nav(0.0, 0.0, 106.0), 106.0)
    (p,) = plans(m.handle_field(jet_field("fc", stamp=106.0, scale=-1.0), 106.0))  # same id, reversed jet
    assert p.reason == "current" and p.current_field == "fc" and p.waypoints != first.waypoints
    assert m.active is not None and m.active.checked_field == ("fc", 106.0)


def test_a_3d_field_on_a_3d_map():
    m = MissionPlanner(np.zeros((12, 10, 6), dtype=bool),
                       PlannerSettings(cell_size=2.0, origin=(5.0, 0.0, 1.0)))
    m.handle_nav(NavState(stamp=100.0, position=(5.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0)), 100.0)
    z = np.linspace(0.0, 0.3, 4)  # a current along +x growing with depth, on 4 m nodes from (4, -1, 0) m
    vals = np.zeros((7, 6, 4, 3))
    vals[..., 0] = z
    f = CurrentField.from_array(vals, stamp=100.0, id="f3", origin=(4.0, -1.0, 0.0), spacing=(4.0, 4.0, 4.0))
    (n,) = m.handle_field(f, 100.0)
    assert n.data["accepted"] is True and m.cfield is not None and m.cfield.values.shape == (12, 10, 6, 3)
    assert m.cfield.values[0, 0, 0] == pytest.approx((0.025, 0.0, 0.0))  # cell 0 at 1 m depth: 0.1 / 4
    p = plans(m.handle_goal(Goal(stamp=100.0, position=(25.0, 18.0, 11.0), id="g3", cost="time"), 100.0))[0]
    assert p.current_field == "f3" and p.current == pytest.approx((0.025, 0.0, 0.0))
    assert p.waypoints[-1] == (25.0, 18.0, 11.0)
