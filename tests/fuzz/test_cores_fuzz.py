"""The sans-IO cores fed generated (valid) messages in arbitrary order.

MissionPlanner: nothing escapes handle_goal/handle_map/handle_nav/tick, and a rejected goal
or map update leaves the goal, the plan and the occupancy exactly as they were.
ControllerCore: nothing escapes on_plan/on_current/tick, and every command is finite and
within the vehicle's top speed. The estimator's filter is covered through
EstimatorService.handle in test_services_fuzz.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.messages import Goal, MapUpdate, NavState, Notice, Origin, Plan
from services.controller.core import ControllerCore, ControllerSettings
from services.planner.mission import MissionPlanner, PlannerSettings
from tests.fuzz.strategies import COUNT, coords, estimates, goals, map_updates, navs, plans

CORE = settings(max_examples=250, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

OCC2 = np.zeros((8, 6), dtype=bool)
OCC2[3:5, 1:4] = True  # a block
OCC2[6:, :] = False
OCC2[6, :] = True  # a wall: x = 7 is unreachable from x < 6
OCC3 = np.zeros((5, 4, 3), dtype=bool)
OCC3[2, :, :2] = True


def planner_inputs(n: int) -> st.SearchStrategy[list[tuple[str, object]]]:
    one = st.one_of(st.tuples(st.just("goal"), goals(n)), st.tuples(st.just("map"), map_updates(n)),
                    st.tuples(st.just("nav"), navs(n)), st.tuples(st.just("nav"), st.builds(
                        NavState, stamp=st.just(1.7e9), position=coords(n, 0.0, 3.0),
                        velocity=st.just((0.0,) * n))),
                    st.tuples(st.just("tick"), st.floats(0, 2e9)),
                    st.tuples(st.just("origin"), st.builds(
                        Origin, stamp=st.just(1.7e9), latitude=st.floats(46.99995, 47.00005),
                        longitude=st.floats(7.99995, 8.00005), altitude=st.floats(-5.0, 5.0))))
    return st.lists(one, min_size=1, max_size=8)


def snapshot(p: MissionPlanner) -> tuple[object, object, object, bytes, int | None]:
    a = p.active
    return (a, p.current_plan(), None if a is None else a.goal, p.occ.tobytes(),
            None if a is None else a.seq)


@CORE
@given(inputs=planner_inputs(2), geo=st.booleans())
def test_mission_planner_2d(inputs: list[tuple[str, object]], geo: bool) -> None:
    run_planner(OCC2, inputs, geo)


@CORE
@given(inputs=planner_inputs(3), geo=st.booleans())
def test_mission_planner_3d(inputs: list[tuple[str, object]], geo: bool) -> None:
    run_planner(OCC3, inputs, geo)


def test_wrong_dimension_nav_after_a_plan_is_ignored() -> None:
    p = MissionPlanner(OCC3, PlannerSettings(nav_timeout=1e13))
    p.handle_nav(NavState(stamp=1.0, position=(0.0, 0.0, 0.0), velocity=(0.0, 0.0, 0.0)), 1.0)
    assert any(isinstance(o, Plan) for o in p.handle_goal(Goal(stamp=1.0, position=(4.0, 3.0, 0.0)), 2.0))
    plan = p.current_plan()
    assert p.handle_nav(NavState(stamp=3.0, position=(9.0, 9.0), velocity=(0.0, 0.0)), 5.0) == []
    assert p.current_plan() is plan


def run_planner(occ: np.ndarray, inputs: list[tuple[str, object]], geo: bool = False) -> None:
    """``geo``: a georeferenced map (cell 0 near the EKF origins generated), else origin (0.5, -1(, 0))."""
    place = (dict(origin_geo=(47.0, 8.0)) if geo
             else dict(origin=(0.5, -1.0, 0.0)[: occ.ndim]))
    p = MissionPlanner(occ, PlannerSettings(nav_timeout=1e13, nav_wait=5.0, **place))  # type: ignore[arg-type]
    now = 1.7e9
    for kind, msg in inputs:
        COUNT["MissionPlanner"] += 1
        now += 0.7
        before = snapshot(p)
        occ_id = id(p.occ)
        if kind == "goal":
            assert isinstance(msg, Goal)
            outs = p.handle_goal(msg, now)
        elif kind == "map":
            assert isinstance(msg, MapUpdate)
            outs = p.handle_map(msg, now)
        elif kind == "nav":
            assert isinstance(msg, NavState)
            outs = p.handle_nav(msg, now)
        elif kind == "tick":
            outs = p.tick(float(msg))  # type: ignore[arg-type]
        else:
            assert isinstance(msg, Origin)
            outs = p.handle_origin(msg, now)
        assert id(p.occ) == occ_id
        kinds = [o.kind for o in outs if isinstance(o, Notice)]
        for o in outs:
            if isinstance(o, Notice):
                assert o.message and o.level in ("info", "warning", "error")
            else:
                assert isinstance(o, Plan) and len(o.waypoints[0]) == p.ndim
        if kind in ("goal", "map") and ("goal_rejected" in kinds or "map_rejected" in kinds):
            after = snapshot(p)
            assert after[0] is before[0] and after[1] is before[1] and after[2] is before[2]
            assert after[3] == before[3] and after[4] == before[4]
            assert not any(isinstance(o, Plan) for o in outs)
        if "goal_rejected" in kinds:
            msg_ = next(o for o in outs if isinstance(o, Notice) and o.kind == "goal_rejected").message
            assert "field '" in msg_ or "vehicle" in msg_ or "path" in msg_, msg_


def controller_inputs(n: int) -> st.SearchStrategy[list[tuple[str, object]]]:
    one = st.one_of(st.tuples(st.just("plan"), plans(n)), st.tuples(st.just("current"), estimates(n)),
                    st.tuples(st.just("tick"), st.tuples(coords(3, -1e6, 1e6) | coords(3),
                                                         st.booleans(), st.booleans())),
                    st.tuples(st.just("alive"), st.booleans()))
    return st.lists(one, min_size=1, max_size=12)


@CORE
@given(compensation=st.booleans(), inputs=st.sampled_from([2, 3]).flatmap(controller_inputs))
def test_controller_core(compensation: bool, inputs: list[tuple[str, object]]) -> None:
    c = ControllerCore(ControllerSettings(compensation=compensation))
    now = 1.7e9
    for kind, arg in inputs:
        COUNT["ControllerCore"] += 1
        now += 0.05
        if kind == "plan":
            c.on_plan(arg, now)  # type: ignore[arg-type]
        elif kind == "current":
            c.on_current(arg, now)  # type: ignore[arg-type]
        elif kind == "alive":
            c.on_estimator_presence(bool(arg))
        else:
            pos, link_ok, engaged = arg  # type: ignore[misc]
            res = c.tick(now, pos, link_ok, engaged)
            if res.command is not None:
                assert len(res.command) == 3
                assert all(math.isfinite(x) for x in res.command)
                assert math.hypot(*res.command) <= c.s.max_speed + 1e-9
