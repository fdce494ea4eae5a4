"""SITL: the vehicle's size in the closed loop (docs/planner.md, "The vehicle's size"). The real router,
planner, estimator, controller and simulator as processes; the simulator counts a collision when the
hull (a disc of ``[vehicle] radius`` 0.29 m, a BlueROV2's circumscribed radius) overlaps an obstacle
cell. On a 0.25 m grid the point plan around the block passes 0.18 m from its corner -- the hull
would hit it -- while the plan on the inflated map (radius + ``[planner] clearance`` 0.3 m) arrives
with the hull clear all the way."""

from __future__ import annotations

import numpy as np
import pytest

from bench.support.harness import running, wait_for
from bench.support.missions import converged_current, fly
from protocol.messages import Goal, NavState, Plan
from protocol.scenario import load_scenario
from services.planner.mission import MissionPlanner, PlannerSettings
from sim.physics import ObstacleMap

pytestmark = [pytest.mark.sitl, pytest.mark.process]

RADIUS, CLEARANCE, CELL = 0.29, 0.3, 0.25
START, GOAL = (2.0, 2.0), (11.0, 9.0)


def scenario(path, *, radius: float, clearance: float) -> str:
    block = [[x, y] for x in range(20, 36) for y in range(16, 32)]  # [4.875, 8.875] x [3.875, 7.875] m
    path.write_text("\n".join([
        "[map]", "size = [56, 48]", f"obstacles = {block}", f"cell_size = {CELL}", "",
        "[vehicle]", f"start = {list(START)}", "speed = 1.0", "max_speed = 2.0", f"radius = {radius}", "",
        "[planner]", f"clearance = {clearance}", "",
        "[current]", 'model = "uniform"', "speed = 0.3", "direction_deg = 90.0", "",
        "[sim]", "ekf_delay_s = 1.0", ""]))
    return path


def plan_clearance(grid: ObstacleMap, plan: Plan) -> float:
    """[m] the hull's least clearance along the plan's polyline (dense samples)."""
    wps = np.asarray(plan.waypoints)
    pts = [a + t * (b - a) for a, b in zip(wps, wps[1:], strict=False) for t in np.linspace(0, 1, 50)]
    return min(grid.clearance(p) for p in pts)


def test_the_inflated_plan_flies_clear_where_the_point_plan_grazes(tmp_path):
    path = scenario(tmp_path / "size.toml", radius=RADIUS, clearance=CLEARANCE)
    sc = load_scenario(path)
    hull = ObstacleMap(sc.occupancy(), CELL, radius=RADIUS)
    with running(tmp_path, path) as st:
        wait_for(lambda: converged_current(st), 30, "the current estimate to converge")
        outcome, plan, track, collided = fly(st, "sized", goal=list(GOAL))
        assert outcome == "reached"
        assert plan_clearance(hull, plan) >= CLEARANCE - 1e-6  # the plan: radius + clearance away
        # the point vehicle's planner from where the flight's plan starts (the vehicle drifts a little
        # while the current estimate converges)
        point = MissionPlanner(sc.occupancy(), PlannerSettings(cell_size=CELL))
        start = plan.waypoints[0]
        point.handle_nav(NavState(stamp=0.0, position=(*start, 0.0), velocity=(0.0, 0.0, 0.0)), 0.0)
        (point_plan,) = [o for o in point.handle_goal(Goal(stamp=0.0, position=GOAL, id="p"), 0.0)
                         if isinstance(o, Plan)]
        assert plan_clearance(hull, point_plan) < -0.1  # its hull would cut 0.1 m into the block
        assert plan.length > point_plan.length
        truth = [t for t in st.rec.snapshot("truth") if t.armed]
        assert truth and not collided and truth[-1].collisions == 0
        least = min(hull.clearance(p[:2]) for p in track)
        assert least > 0.0, f"the hull came within {least:.3f} m of an obstacle"
        print(f"plan {plan.length:.2f} m (point plan {point_plan.length:.2f} m), least true hull "
              f"clearance {least:.3f} m over {len(track)} truth samples")
