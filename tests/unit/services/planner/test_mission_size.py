"""The planner with the vehicle's size (MissionPlanner with radius + clearance): plans on the inflated
map keep the hull clear, a goal too near an obstacle is refused naming it, a vehicle inside the
inflated band still gets a plan, map updates re-inflate and re-plan, radius 0 is today's planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol.messages import Goal, MapUpdate, NavState, Notice, Plan
from services.planner.inflate import inflate
from services.planner.mission import MissionPlanner, PlannerSettings


def nav(x: float, y: float, t: float = 100.0) -> NavState:
    return NavState(stamp=t, position=(x, y, 0.0), velocity=(0.0, 0.0, 0.0))


def plans(outs) -> list[Plan]:
    return [o for o in outs if isinstance(o, Plan)]


def notices(outs, kind: str) -> list[Notice]:
    return [o for o in outs if isinstance(o, Notice) and o.kind == kind]


def clearance_of(wps, occ: np.ndarray, cell: float) -> float:
    """[m] the least distance from the polyline ``wps`` [m] to an obstacle square (dense samples)."""
    cells = np.argwhere(occ).astype(float)
    worst = math.inf
    for a, b in zip(wps, wps[1:], strict=False):
        pts = np.asarray(a)[None] + np.linspace(0, 1, 200)[:, None] * (np.asarray(b) - np.asarray(a))[None]
        g = pts / cell
        gap = np.maximum(np.abs(g[:, None, :] - cells[None]) - 0.5, 0.0)
        worst = min(worst, float(np.sqrt((gap ** 2).sum(axis=2)).min()) * cell)
    return worst


def block_map() -> np.ndarray:
    occ = np.zeros((40, 40), dtype=bool)
    occ[16:24, 12:28] = True  # a block between start and goal, [3.875, 5.875] x [2.875, 6.875] m
    return occ


@pytest.mark.parametrize("smooth", [False, True])
def test_the_plan_keeps_radius_plus_clearance_from_every_obstacle(smooth):
    occ, cell = block_map(), 0.25
    point = MissionPlanner(occ, PlannerSettings(cell_size=cell, smooth=smooth))
    sized = MissionPlanner(occ, PlannerSettings(cell_size=cell, smooth=smooth, radius=0.29, clearance=0.11))
    goal = Goal(stamp=100.0, position=(7.5, 7.5), id="g")
    lengths = []
    for mp in (point, sized):
        mp.handle_nav(nav(1.5, 1.0), 100.0)
        (p,) = plans(mp.handle_goal(goal, 100.0))
        lengths.append(p.length)
        wps = p.waypoints
        if mp is point:
            assert clearance_of(wps, occ, cell) < 0.29  # the point plan grazes the block with the hull
        else:
            # cell centres and the field's moves: radius + clearance; smoothed segments may cut up to
            # half a cell diagonal into the margin (docs/planner.md)
            need = 0.40 - (0.5 * math.sqrt(2) * cell if smooth else 0.0)
            assert clearance_of(wps[1:], occ, cell) >= need - 1e-9
    assert lengths[1] > lengths[0]


def test_radius_zero_is_the_point_planner():
    occ = block_map()
    a = MissionPlanner(occ, PlannerSettings(cell_size=0.25))
    b = MissionPlanner(occ, PlannerSettings(cell_size=0.25, radius=0.0, clearance=0.0))
    assert np.array_equal(a.occ, occ) and np.array_equal(b.occ, occ)
    for mp in (a, b):
        mp.handle_nav(nav(1.5, 1.0), 100.0)
    pa = plans(a.handle_goal(Goal(stamp=100.0, position=(7.5, 7.5), id="g"), 100.0))[0]
    pb = plans(b.handle_goal(Goal(stamp=100.0, position=(7.5, 7.5), id="g"), 100.0))[0]
    assert pa.waypoints == pb.waypoints


def test_a_goal_too_near_an_obstacle_is_refused_naming_it_and_nothing_changes():
    mp = MissionPlanner(block_map(), PlannerSettings(cell_size=0.25, radius=0.29, clearance=0.11))
    mp.handle_nav(nav(1.5, 1.0), 100.0)
    outs = mp.handle_goal(Goal(stamp=100.0, position=(3.6, 4.0), id="near"), 100.0)  # 0.275 m off the block
    (rej,) = notices(outs, "goal_rejected")
    assert rej.data == {"field": "position"} and "obstacle cell [16, 16]" in rej.message
    assert "radius + clearance (0.4 m)" in rej.message and mp.active is None
    outs = mp.handle_goal(Goal(stamp=100.0, position=(0.1, 5.0), id="edge"), 100.0)
    assert "the map's edge" in notices(outs, "goal_rejected")[0].message
    outs = mp.handle_goal(Goal(stamp=100.0, position=(4.5, 4.5), id="in"), 100.0)
    assert "lies in obstacle cell" in notices(outs, "goal_rejected")[0].message


def test_a_vehicle_inside_the_inflated_band_plans_from_the_nearest_free_cell():
    mp = MissionPlanner(block_map(), PlannerSettings(cell_size=0.25, radius=0.5, clearance=0.25))
    mp.handle_nav(nav(3.7, 4.0), 100.0)  # 0.175 m from the block: 3 cells deep in the band
    (p,) = plans(mp.handle_goal(Goal(stamp=100.0, position=(1.0, 1.0), id="g"), 100.0))
    assert p.waypoints[0] == pytest.approx((3.7, 4.0))
    assert not mp.occ[tuple(int(round(c / 0.25)) for c in p.waypoints[1])]


def test_a_map_update_re_inflates_and_re_plans_and_a_goal_made_too_near_is_dropped():
    occ = np.zeros((40, 40), dtype=bool)
    mp = MissionPlanner(occ, PlannerSettings(cell_size=0.25, radius=0.29, clearance=0.11))
    mp.handle_nav(nav(1.0, 5.0), 100.0)
    (p0,) = plans(mp.handle_goal(Goal(stamp=100.0, position=(9.0, 5.0), id="g"), 100.0))
    assert p0.length == pytest.approx(8.0)
    wall = tuple((5.0, y * 0.25) for y in range(12, 28))  # across the straight line
    outs = mp.handle_map(MapUpdate(stamp=100.0, add=wall), 100.0)
    assert notices(outs, "map_updated")[0].data["changed"] == 16
    (p1,) = plans(outs)
    raw = mp.cspace.raw
    assert raw.sum() == 16 and np.array_equal(mp.occ, inflate(raw, 0.4 / 0.25))
    assert clearance_of(p1.waypoints, raw, 0.25) >= 0.40 - 1e-9 and p1.length > p0.length
    # an obstacle beside the goal: its cell is now too near, the goal is dropped with a stop plan
    outs = mp.handle_map(MapUpdate(stamp=100.0, add=((9.25, 5.0),)), 100.0)
    (drop,) = notices(outs, "no_path")
    assert "too near an obstacle" in drop.message and mp.active is None
    assert plans(outs)[0].reason == "stop"
    # removing the obstacles frees the band again, exactly
    mp.handle_map(MapUpdate(stamp=100.0, remove=(*wall, (9.25, 5.0))), 100.0)
    assert not mp.cspace.raw.any() and np.array_equal(mp.occ, inflate(occ, 0.4 / 0.25))
    assert mp.occ[0].all() and not mp.occ[2:-2, 2:-2].any()  # only the map's edge band is left


def test_a_bad_radius_or_clearance_is_refused():
    for kw in ({"radius": -0.1}, {"clearance": math.nan}, {"radius": math.inf}):
        with pytest.raises(ValueError, match="radius|clearance"):
            MissionPlanner(np.zeros((5, 5), dtype=bool), PlannerSettings(**kw))
