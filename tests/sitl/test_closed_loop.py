"""SITL: the real router, planner, estimator, controller and simulator as processes on
loopback, driven only through Zenoh (and the simulator's MAVLink link), as a user would.

2D map 14 x 12 m with a block in the middle; the vehicle goes from (2, 2) to (11, 9) at
1 m/s in a 0.5 m/s current from several directions. With compensation (CBNNP) it arrives
without collision and its track stays within 0.3 m of the plan; without (BNNP) it drifts
measurably farther.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import msgpack
import pytest

from protocol import keys
from services.controller.guidance import max_cross_track
from tests.sitl.harness import Stack, scenario_toml, track_length, wait_for

pytestmark = pytest.mark.sitl

SIZE = [14, 12]
BLOCK = [[x, y] for x in range(5, 9) for y in range(4, 8)]
START = [2.0, 2.0]
GOAL = [11.0, 9.0]


def write_scenario(tmp: Path, name: str, **kw) -> Path:
    path = tmp / f"{name}.toml"
    args = dict(size=SIZE, obstacles=BLOCK, start=START, current_speed=0.5, direction_deg=0.0)
    args.update(kw)
    path.write_text(scenario_toml(**args))
    return path


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sitl2d")
    st = Stack(tmp, write_scenario(tmp, "base"))
    try:
        st.start_all()
        st.connect()
        st.wait_alive()
        st.wait_nav()
        yield st
    finally:
        st.close()
        st.stop_all()


def restart_sim(st: Stack, scenario: Path) -> None:
    """A fresh vehicle at the start in a new current; a fresh estimator."""
    st.stop("sim")
    st.stop("estimator")
    st.scenario = scenario
    n_truth = len(st.rec.snapshot("truth"))
    st.start("sim", "estimator")
    st.wait_alive()
    wait_for(lambda: len(st.rec.snapshot("truth")) > n_truth + 5, 30, "truth from the new simulator")


def converged_current(st: Stack, tol: float = 0.05) -> bool:
    cur, truth = st.rec.snapshot("current"), st.rec.snapshot("truth")
    if not cur or not truth:
        return False
    est, true = cur[-1].velocity, truth[-1].current
    return cur[-1].valid and math.dist(est[: len(true)], true) <= tol


def fly(st: Stack, goal_id: str, goal=GOAL, timeout: float = 60.0, must_end: bool = True):
    """Send a goal and wait for its end (arrival, no path, rejection); without ``must_end``
    give up quietly after ``timeout`` [s]. Returns (outcome, first plan, track, collided)."""
    n_ev = len(st.rec.snapshot("events"))
    t0 = time.time()
    st.send_goal(goal, goal_id)
    st.wait_event("goal_accepted", goal_id, timeout=15, since=n_ev)
    plan = wait_for(lambda: next((p for p in st.rec.snapshot("plans") if p.goal_id == goal_id), None),
                    10, "the plan")

    def done():
        st.check_running()
        for e in st.rec.snapshot("events")[n_ev:]:
            if e.kind == "goal_reached" and e.goal_id == goal_id:
                return "reached"
            if e.kind in ("no_path", "goal_rejected") and e.goal_id == goal_id:
                return e.kind
        return None

    if must_end:
        outcome = wait_for(done, timeout, f"arrival of {goal_id}")
    else:
        deadline = time.monotonic() + timeout
        while (outcome := done()) is None and time.monotonic() < deadline:
            time.sleep(0.1)
    track = st.track_between(t0, time.time())
    collided = any(t.collided for t in st.rec.snapshot("truth") if t.stamp >= t0)
    return outcome, plan, track, collided


@pytest.mark.parametrize("direction", [0.0, 135.0, 270.0])
def test_compensated_mission_arrives_on_the_plan(stack, tmp_path, direction):
    restart_sim(stack, write_scenario(tmp_path, f"dir{int(direction)}", direction_deg=direction))
    wait_for(lambda: converged_current(stack), 30, "the current estimate to converge")
    outcome, plan, track, collided = fly(stack, f"cbnnp-{int(direction)}")
    assert outcome == "reached"
    assert not collided
    assert plan.waypoints[-1] == tuple(GOAL)
    xt = max_cross_track([p[:2] for p in track], plan.waypoints)
    assert xt <= 0.3, f"track left the plan by {xt:.3f} m"
    assert math.dist(track[-1][:2], GOAL) <= 0.5
    assert track_length(track) < plan.length * 1.15


def test_without_compensation_drifts_farther(stack, tmp_path):
    """The paper's BNNP baseline: v_d sent as is; in a cross current it leaves the plan."""
    stack.stop("controller")
    stack.extra["controller"] = ["--no-compensation"]
    try:
        stack.start("controller")
        restart_sim(stack, write_scenario(tmp_path, "bnnp", direction_deg=315.0))
        wait_for(lambda: converged_current(stack), 30, "the current estimate to converge")
        # BNNP may never arrive: near the goal v_d ramps down below the current
        outcome, plan, track, collided = fly(stack, "bnnp-315", timeout=40, must_end=False)
        xt = max_cross_track([p[:2] for p in track], plan.waypoints)
        assert xt > 0.6, f"BNNP stayed within {xt:.3f} m of its first plan"
        setpoints = [sp for _, sp in stack.rec.snapshot("setpoints") if sp.goal_id == "bnnp-315"]
        assert setpoints and all(not sp.compensation for sp in setpoints)
        assert all(sp.v_plan == sp.v_desired for sp in setpoints)
    finally:
        stack.stop("controller")
        stack.extra.pop("controller")
        stack.start("controller")
        stack.wait_alive()


def test_goal_as_json_and_as_msgpack_are_accepted(stack):
    n = len(stack.rec.snapshot("events"))
    stack.put(keys.goal(stack.vehicle), b'{"position": [3.0, 2.0], "id": "json-goal"}', "zenoh/bytes")
    stack.wait_event("goal_accepted", "json-goal", since=n, timeout=15)
    stack.put(keys.goal(stack.vehicle), msgpack.packb({"position": [2.0, 3.0], "id": "mp-goal",
                                                       "stamp": time.time()}))
    stack.wait_event("goal_accepted", "mp-goal", since=n, timeout=15)
    stack.wait_event("goal_reached", "mp-goal", since=n, timeout=30)


def test_bad_goal_is_rejected_with_reason(stack):
    n = len(stack.rec.snapshot("events"))
    stack.put(keys.goal(stack.vehicle), b'{"position": "9,9", "id": "bad"}', "text/plain")
    ev = stack.wait_event("goal_rejected", since=n, timeout=15)
    assert "position" in ev.message and ev.level == "warning"
    stack.put(keys.goal(stack.vehicle), b'{"position": [6.0, 5.0], "id": "in-rock"}', "text/plain")
    ev = stack.wait_event("goal_rejected", "in-rock", since=n, timeout=15)
    assert "obstacle" in ev.message
