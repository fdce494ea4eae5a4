"""The simulator's hull collision rule (sim/physics.py, ObstacleMap(radius=...)): the disc/ball overlap
against a brute-force distance, the planner's configuration space agreeing with it cell by cell, a graze
the point rule misses, the contact located and held, radius 0 the point rule, and the same rule on both
simulated vehicles (sim.world and sim.json_fdm)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from protocol.messages import VelocitySemantics
from protocol.scenario import CurrentSpec
from services.planner.inflate import inflate
from sim import hydro
from sim import json_fdm as jf
from sim import rigid_body as rb
from sim.currents import Uniform, make_current
from sim.physics import STANDOFF, BodyState, ObstacleMap
from sim.world import World


def hull_distance(grid: ObstacleMap, p: np.ndarray) -> float:
    """Brute force: distance [m] from ``p`` to the nearest obstacle square/cube or the map's edge."""
    g = (p - grid.origin) / grid.cell_size
    edge = min(min(g + 0.5), min(np.asarray(grid.shape) - 0.5 - g))
    cells = np.argwhere(grid.occ)
    inner = (np.sqrt((np.maximum(np.abs(cells - g) - 0.5, 0.0) ** 2).sum(axis=1)).min()
             if len(cells) else math.inf)
    return float(min(edge, inner)) * grid.cell_size


@pytest.mark.parametrize("shape", [(15, 12), (8, 7, 6)])
def test_hull_overlap_is_the_distance_to_the_nearest_obstacle_below_the_radius(shape):
    rng = np.random.default_rng(len(shape))
    occ = rng.random(shape) < 0.08
    for radius in (0.1, 0.29, 0.6, 1.3):
        grid = ObstacleMap(occ, 0.5, origin=tuple(rng.normal(size=len(shape))), radius=radius)
        for _ in range(300):
            p = grid.origin + rng.uniform(-0.3, np.asarray(shape) * 0.5 - 0.2)
            d = hull_distance(grid, p)
            assert grid.clearance(p) == pytest.approx(d - radius, abs=1e-12)
            if abs(d - radius) > 1e-9:
                assert grid.hull_overlaps(p) == (d < radius), (p, d, radius)
                assert grid.free_at(p) == (d >= radius)


@pytest.mark.parametrize("shape", [(20, 16), (8, 9, 7)])
def test_the_planners_configuration_space_is_the_simulators_hull_rule_at_cell_centres(shape):
    rng = np.random.default_rng(7 + len(shape))
    occ = rng.random(shape) < 0.07
    for radius, cell in ((0.29, 0.25), (0.4, 1.0), (0.55, 1.0), (1.1, 0.5)):
        grid = ObstacleMap(occ, cell, radius=radius)
        cspace = inflate(occ, radius / cell)
        for c in np.ndindex(*shape):
            if not occ[c]:
                assert cspace[c] == grid.hull_overlaps(np.asarray(c) * cell), (c, radius, cell)


def test_a_graze_the_point_rule_misses_is_a_collision_with_the_hull_stopped_at_the_contact():
    occ = np.zeros((20, 20), dtype=bool)
    occ[10, 5] = True  # the square [9.5, 10.5] x [4.5, 5.5]
    p0, p1 = np.array([2.0, 4.2]), np.array([18.0, 4.2])  # passes 0.3 m below it
    assert ObstacleMap(occ, 1.0).trace(p0, p1)[0] is False
    grid = ObstacleMap(occ, 1.0, radius=0.29)
    assert grid.trace(p0, p1)[0] is False  # 0.3 m > 0.29 m: clear
    grid = ObstacleMap(occ, 1.0, radius=0.35)
    hit, stop = grid.trace(p0, p1)
    assert hit
    # first contact where the disc reaches the square's corner (9.5, 4.5): dx = sqrt(0.35^2 - 0.3^2)
    contact = 9.5 - math.sqrt(0.35**2 - 0.3**2)
    assert contact - 2 * STANDOFF <= stop[0] <= contact and stop[1] == pytest.approx(4.2)
    assert not grid.hull_overlaps(stop) and grid.hull_overlaps(stop + [2 * STANDOFF, 0.0])
    # the map's edge counts: a disc that leaves the map collides
    hit, stop = grid.trace(np.array([3.0, 3.0]), np.array([3.0, -2.0]))
    assert hit and stop[1] == pytest.approx(-0.5 + 0.35, abs=2 * STANDOFF)
    # a hull that starts a step overlapping moves freely (to get out) but reports it
    assert grid.trace(np.array([9.5, 4.3]), np.array([9.5, 3.0])) == (True, pytest.approx([9.5, 3.0]))


def test_radius_zero_is_the_point_rule_bit_for_bit():
    rng = np.random.default_rng(5)
    occ = rng.random((30, 30)) < 0.15
    a, b = ObstacleMap(occ, 0.7, origin=(0.3, -0.2)), ObstacleMap(occ, 0.7, origin=(0.3, -0.2), radius=0.0)
    for _ in range(2000):
        p0, p1 = rng.uniform(-1, 21, size=2), rng.uniform(-1, 21, size=2)
        ha, sa = a.trace(p0, p1)
        hb, sb = b.trace(p0, p1)
        assert ha == hb and np.array_equal(sa, sb)
        assert a.free_at(p0) == b.free_at(p0)


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf])
def test_a_bad_radius_is_refused(bad):
    with pytest.raises(ValueError, match="radius"):
        ObstacleMap(np.zeros((4, 4)), 1.0, radius=bad)


def _wall() -> np.ndarray:
    occ = np.zeros((12, 12), dtype=bool)
    occ[8, 0:12] = True  # a wall at x in [7.5, 8.5]
    return occ


def test_both_simulated_vehicles_stop_with_the_hull_off_the_wall():
    """One rule for both: the emulator's world and the JSON physics' body stop radius short of it."""
    radius = 0.3
    w = World(grid=ObstacleMap(_wall(), 1.0, radius=radius), state=BodyState.at((5.0, 5.0)),
              current=make_current(CurrentSpec(), 2), tau=0.3, max_speed=2.0, depth=2.0,
              semantics=VelocitySemantics.WATER_RELATIVE)
    starts = [w.advance(0.1, np.array([1.0, 0.0])) for _ in range(60)]
    assert sum(starts) == 1 and w.collisions == 1 and w.in_contact
    assert w.state.position[0] == pytest.approx(7.5 - radius, abs=1e-5)

    core = jf.FdmCore(body=rb.Body(), current=Uniform(2, np.zeros(2)),
                      grid=ObstacleMap(_wall(), 1.0, radius=radius), ndim=2, start=(5.0, 5.0, 0.0))
    fwd = hydro.pwm_from_outputs(hydro.mix_vectored(0.6, 0.0, 0.0))
    started = [core.on_frame(jf.ServoFrame(400, n, fwd + (0,) * 10))[1] for n in range(1, 4000)]
    assert sum(started) == 1 and core.collisions == 1 and core.truth().collided
    assert core.truth().position[0] == pytest.approx(7.5 - radius, abs=1e-5)
    # the point vehicle goes on to the wall itself
    point = jf.FdmCore(body=rb.Body(), current=Uniform(2, np.zeros(2)), grid=ObstacleMap(_wall(), 1.0),
                       ndim=2, start=(5.0, 5.0, 0.0))
    for n in range(1, 4000):
        point.on_frame(jf.ServoFrame(400, n, fwd + (0,) * 10))
    assert 7.4 < point.truth().position[0] < 7.5


def test_the_json_physics_takes_the_hull_from_the_scenario(tmp_path):
    from protocol.scenario import ScenarioError
    from sim.json_physics import build_core

    text = ('[map]\nsize = [12, 12]\nobstacles = [[8, 5]]\n\n[vehicle]\nstart = [{x}, 5.0]\nradius = 0.3\n\n'
            '[current]\nmodel = "uniform"\nspeed = 0.0\n')
    path = tmp_path / "s.toml"
    path.write_text(text.format(x=5.0))
    assert build_core(path).grid.radius == 0.3
    path.write_text(text.format(x=7.3))  # 0.2 m from the obstacle cell: the hull overlaps it
    with pytest.raises(ScenarioError, match="is in an obstacle"):
        build_core(path)
