"""MissionPlanner with time / energy costs: the goal's cost, the estimate it plans in, and re-planning when
the estimate changes (threshold, rate cap, no flip between near-equal plans)."""

from __future__ import annotations

import numpy as np
import pytest

from protocol.errors import ProtocolError
from protocol.messages import CurrentEstimate, Goal, NavState, Plan
from services.planner.mission import MissionPlanner, PlannerSettings


def nav(x: float, y: float, t: float) -> NavState:
    return NavState(stamp=t, position=(x, y, 0.0), velocity=(0.0, 0.0, 0.0))


def est(vx: float, vy: float, t: float, valid: bool = True) -> CurrentEstimate:
    return CurrentEstimate(stamp=t, velocity=(vx, vy, 0.0), sigma=(0.01, 0.01, 0.01), valid=valid)


def plans(outs) -> list[Plan]:
    return [o for o in outs if isinstance(o, Plan)]


def planner(**kw) -> MissionPlanner:
    occ = np.zeros((20, 12), dtype=bool)
    occ[8:12, 0:9] = True
    m = MissionPlanner(occ, PlannerSettings(cell_size=1.0, speed=1.0, **kw))
    m.handle_nav(nav(1.0, 1.0, 100.0), 100.0)
    return m


def test_a_goal_without_cost_plans_distance_and_says_so():
    m = planner()
    m.handle_current(est(0.4, 0.0, 100.0), 100.0)
    p = plans(m.handle_goal(Goal(stamp=100.0, position=(18.0, 1.0), id="g"), 100.0))[0]
    assert p.cost == "distance" and p.current is None


@pytest.mark.parametrize("cost", ["time", "energy"])
def test_time_and_energy_goals_plan_in_the_latest_valid_estimate(cost):
    m = planner()
    m.handle_current(est(0.4, -0.2, 100.0), 100.0)
    m.handle_current(est(0.9, 0.9, 100.1, valid=False), 100.1)  # not valid: not used
    p = plans(m.handle_goal(Goal(stamp=100.2, position=(18.0, 1.0), id="g", cost=cost), 100.2))[0]
    assert p.cost == cost and p.current == (0.4, -0.2)
    assert p.waypoints[-1] == (18.0, 1.0)


def test_the_configured_cost_applies_to_goals_without_one():
    m = planner(cost="time")
    p = plans(m.handle_goal(Goal(stamp=100.0, position=(18.0, 1.0), id="g"), 100.0))[0]
    assert p.cost == "time" and p.current == (0.0, 0.0)  # before any estimate: still water


def test_replanning_for_the_current_threshold_rate_cap_and_no_flip():
    m = planner(current_threshold=0.1, current_interval=5.0, current_gain=0.02)
    m.handle_current(est(0.0, 0.0, 100.0), 100.0)
    assert plans(m.handle_goal(Goal(stamp=100.0, position=(18.0, 1.0), id="g", cost="time"), 100.0))
    m.handle_nav(nav(1.0, 1.0, 101.0), 101.0)
    assert m.handle_current(est(0.05, 0.05, 101.0), 101.0) == []  # within the threshold
    # a real change, but the new plan is no cheaper than the kept one's path in the new current
    assert m.handle_current(est(0.5, 0.0, 102.0), 102.0) == []
    assert m.active is not None and m.active.checked == (0.5, 0.0) and m.active.assumed == (0.0, 0.0)
    assert m.handle_current(est(0.0, 0.0, 103.0), 103.0) == []  # rate cap: no reconsideration yet


def test_a_cheaper_plan_for_the_new_current_is_published():
    m = planner(current_threshold=0.1, current_interval=5.0, current_gain=-0.5)  # adopt any re-plan
    m.handle_current(est(0.0, 0.0, 100.0), 100.0)
    first = plans(m.handle_goal(Goal(stamp=100.0, position=(18.0, 1.0), id="g", cost="time"), 100.0))[0]
    m.handle_nav(nav(1.0, 1.0, 106.0), 106.0)
    p = plans(m.handle_current(est(0.5, 0.1, 106.0), 106.0))[0]
    assert p.reason == "current" and p.seq == first.seq + 1 and p.current == (0.5, 0.1) and p.cost == "time"


def test_goal_and_plan_fields_are_checked():
    with pytest.raises(ProtocolError, match="cost"):
        Goal(stamp=1.0, position=(1.0, 2.0), cost="fastest")
    with pytest.raises(ProtocolError, match="current"):
        Plan(stamp=1.0, goal_id="g", waypoints=((0.0, 0.0),), length=0.0, method="field", speed=1.0,
             current=(float("nan"), 0.0))
    g = Goal(stamp=1.0, position=(1.0, 2.0), cost="time")
    assert Goal.from_dict(g.to_dict()).cost == "time"
