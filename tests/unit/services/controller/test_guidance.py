"""Path following (services.controller.guidance), alone and in a closed loop with the
paper's compensation (eqs. 4-5) and a literal first-order vehicle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.controller.compensation import compensate
from services.controller.guidance import (
    GuidanceError,
    PathFollower,
    cross_track_distance,
    max_cross_track,
)

L_PATH = [(0.0, 0.0), (6.0, 0.0), (6.0, 6.0)]  # one 90 degree corner
ZIGZAG = [(0.0, 0.0), (3.0, 3.0), (6.0, 0.0), (9.0, 3.0), (12.0, 0.0)]  # 90 degree corners
ZIGZAG45 = [(0.0, 0.0), (4.0, 0.0), (7.0, 3.0), (11.0, 3.0), (14.0, 0.0)]  # 45 degree corners
STAIRS = [(0.0, 0.0), (1.0, 0.0), (2.0, 1.0), (3.0, 1.0), (4.0, 2.0), (5.0, 2.0), (5.0, 3.0),
          (5.0, 4.0), (6.0, 5.0)]  # a raw 8-connected grid path
L_3D = [(0.0, 0.0, 0.0), (5.0, 0.0, 0.0), (5.0, 5.0, 2.0), (5.0, 5.0, 5.0)]


# --------------------------------------------------------------------------- literal cases
def test_on_path_straight_line_follows_tangent_at_plan_speed() -> None:
    pf = PathFollower([(0.0, 0.0), (10.0, 0.0)], 1.0, lookahead=0.8, slowdown_radius=2.0)
    g = pf.command((2.0, 0.0))
    assert g.v_desired == (1.0, 0.0)
    assert g.cross_track == 0.0 and g.segment_index == 0
    assert g.progress == 2.0 and g.distance_to_go == 8.0 and not g.arrived


def test_on_path_diagonal_3d() -> None:
    pf = PathFollower([(0.0, 0.0, 0.0), (6.0, 0.0, 8.0)], 1.5)
    g = pf.command((0.6, 0.0, 0.8))
    assert g.v_desired == pytest.approx((0.9, 0.0, 1.2), abs=1e-12)
    assert g.progress == pytest.approx(1.0)


def test_off_path_point_is_turned_back_towards_the_path() -> None:
    pf = PathFollower([(0.0, 0.0), (10.0, 0.0)], 1.0, lookahead=0.8)
    g = pf.command((2.0, 1.0))
    # carrot at (2.8, 0): v_d = unit(0.8, -1) * 1 m/s
    n = math.hypot(0.8, 1.0)
    assert g.v_desired == pytest.approx((0.8 / n, -1.0 / n), abs=1e-12)
    assert g.cross_track == pytest.approx(1.0)
    assert g.progress == pytest.approx(2.0)


def test_slows_down_inside_slowdown_radius_and_arrives() -> None:
    pf = PathFollower([(0.0, 0.0), (10.0, 0.0)], 1.0, tolerance=0.25, slowdown_radius=2.0)
    g = pf.command((9.0, 0.0))
    assert g.v_desired == pytest.approx((0.5, 0.0))  # 1 m/s * 1 m / 2 m
    assert not g.arrived
    g = pf.command((9.8, 0.0))
    assert g.arrived and g.v_desired == pytest.approx((0.1, 0.0))
    assert pf.command((9.0, 0.0)).arrived  # latched


def test_past_the_goal_points_back_to_it() -> None:
    pf = PathFollower([(0.0, 0.0), (4.0, 0.0)], 1.0, slowdown_radius=2.0)
    for x in (1.0, 2.0, 3.0, 3.8):
        pf.command((x, 0.0))
    g = pf.command((5.0, 0.0))
    assert g.v_desired == pytest.approx((-0.5, 0.0))
    assert g.distance_to_go == pytest.approx(1.0)


def test_first_command_locates_the_vehicle_on_the_whole_path() -> None:
    pf = PathFollower(L_PATH, 1.0, lookahead=0.8)
    g = pf.command((6.0, 4.0))
    assert g.segment_index == 1 and g.progress == pytest.approx(10.0)
    assert g.v_desired == pytest.approx((0.0, 1.0))


def test_progress_is_monotonic_and_never_jumps_back() -> None:
    pf = PathFollower([(0.0, 0.0), (10.0, 0.0)], 1.0, lookahead=0.8)
    pf.command((1.0, 0.0))
    pf.command((2.0, 0.0))
    pf.command((3.0, 0.0))
    g = pf.command((1.0, 0.0))  # the vehicle was pushed back
    assert g.progress == pytest.approx(3.0)
    assert g.v_desired == pytest.approx((1.0, 0.0))  # carrot at 3.8 m, still ahead


def test_hairpin_does_not_skip_to_the_return_leg() -> None:
    hairpin = [(0.0, 0.0), (6.0, 0.0), (6.0, 1.0), (0.0, 1.0)]
    pf = PathFollower(hairpin, 1.0, lookahead=0.8)
    pf.command((1.0, 0.0))
    g = pf.command((1.0, 0.9))  # nearer the return leg, 11 m further along the path
    assert g.segment_index == 0
    assert g.progress <= 1.0 + pf.window
    assert g.cross_track == pytest.approx(0.9)


def test_does_not_skip_a_corner_it_has_not_reached() -> None:
    pf = PathFollower(L_PATH, 1.0, lookahead=0.8)
    pf.command((0.0, 0.0))
    g = pf.command((6.0, 4.0))  # on the second leg, but the progress is at the start
    assert g.segment_index == 0
    assert g.progress == pytest.approx(pf.window)


def test_repeated_waypoints_and_single_point() -> None:
    pf = PathFollower([(0.0, 0.0), (0.0, 0.0), (2.0, 0.0), (2.0, 0.0)], 1.0)
    assert pf.length == 2.0 and pf.points.shape == (2, 2)
    one = PathFollower([(1.0, 1.0)], 1.0, slowdown_radius=2.0)
    g = one.command((0.0, 1.0))
    assert g.v_desired == pytest.approx((0.5, 0.0)) and g.distance_to_go == 1.0


@pytest.mark.parametrize("kwargs", [
    {"waypoints": [], "speed": 1.0},
    {"waypoints": [(0.0, math.nan)], "speed": 1.0},
    {"waypoints": [(0.0, 0.0, 0.0, 0.0)], "speed": 1.0},
    {"waypoints": [(0.0, 0.0)], "speed": 0.0},
    {"waypoints": [(0.0, 0.0)], "speed": 1.0, "lookahead": -1.0},
    {"waypoints": [(0.0, 0.0)], "speed": 1.0, "tolerance": math.inf},
])
def test_bad_parameters_raise(kwargs: dict) -> None:
    with pytest.raises(GuidanceError):
        PathFollower(**kwargs)


def test_cross_track_feedback_literal() -> None:
    pf = PathFollower([(0.0, 0.0), (10.0, 0.0)], 1.0, lookahead=0.8, cross_gain=2.0)
    g = pf.command((2.0, 0.1))
    # the carrot's unit(0.8, -0.1) at 1 m/s plus 2 /s * 0.1 m back towards the foot (2, 0)
    n = math.hypot(0.8, 0.1)
    assert g.v_desired == pytest.approx((0.8 / n, -0.1 / n - 0.2), abs=1e-12)
    assert g.cross_track == pytest.approx(0.1)
    assert pf.command((3.0, 0.0)).v_desired == (1.0, 0.0)  # on the path: nothing added


def test_cross_track_feedback_is_bounded_by_cross_max() -> None:
    pf = PathFollower([(0.0, 0.0), (10.0, 0.0)], 1.0, lookahead=0.8, cross_gain=2.0, cross_max=0.5)
    g = pf.command((2.0, 1.0))  # 2 /s * 1 m = 2 m/s, shortened to 0.5 m/s
    n = math.hypot(0.8, 1.0)
    assert g.v_desired == pytest.approx((0.8 / n, -1.0 / n - 0.5), abs=1e-12)


def test_cross_track_feedback_of_a_slow_plan_is_bounded_by_its_speed() -> None:
    pf = PathFollower([(0.0, 0.0), (10.0, 0.0)], 0.1, lookahead=0.8, cross_gain=3.0, cross_max=1.0)
    g = pf.command((2.0, 0.17))  # 3 /s * 0.17 m = 0.51 m/s, shortened to the plan's 0.1 m/s
    n = math.hypot(0.8, 0.17)
    assert g.v_desired == pytest.approx((0.1 * 0.8 / n, -0.1 * 0.17 / n - 0.1), abs=1e-12)
    assert math.hypot(*g.v_desired) <= 2.0 * 0.1  # the carrot's speed plus at most as much back


def test_cross_track_feedback_vertical_gain_3d() -> None:
    pf = PathFollower([(0.0, 0.0, 0.0), (10.0, 0.0, 0.0)], 1.0, lookahead=0.8, cross_gain=3.0,
                      cross_gain_z=1.0)
    g = pf.command((2.0, 0.1, 0.2))
    d = np.array([0.8, -0.1, -0.2])
    want = d / np.linalg.norm(d) + np.array([0.0, -0.3, -0.2])  # 3 /s across, 1 /s vertically
    assert g.v_desired == pytest.approx(tuple(want), abs=1e-12)
    same = PathFollower([(0.0, 0.0, 0.0), (10.0, 0.0, 0.0)], 1.0, lookahead=0.8, cross_gain=3.0)
    assert same.cross_gain_z == 3.0  # the vertical gain defaults to the horizontal one


@pytest.mark.parametrize("kwargs", [{"cross_gain": -1.0}, {"cross_gain_z": math.nan},
                                    {"cross_max": 0.0}, {"cross_gain": True}])
def test_bad_cross_track_feedback_raises(kwargs: dict) -> None:
    with pytest.raises(GuidanceError, match=next(iter(kwargs))):
        PathFollower(L_PATH, 1.0, **kwargs)


def test_bad_position_raises() -> None:
    pf = PathFollower(L_PATH, 1.0)
    with pytest.raises(GuidanceError):
        pf.command((1.0, math.inf))
    with pytest.raises(GuidanceError):
        pf.command((1.0, 0.0, 0.0))


def test_cross_track_distance_literal() -> None:
    assert cross_track_distance((3.0, 1.0), L_PATH) == 1.0
    assert cross_track_distance((7.0, 3.0), L_PATH) == 1.0
    assert cross_track_distance((7.0, -1.0), L_PATH) == pytest.approx(math.sqrt(2.0))
    assert cross_track_distance((5.0, 5.0, 2.0), L_3D) == 0.0
    assert max_cross_track([(0.0, 0.5), (3.0, -0.25)], L_PATH) == 0.5


# --------------------------------------------------------------------------- closed loop
TAU = 0.5  # [s] vehicle velocity time constant
MAX_SPEED = 2.0  # [m/s] through the water
CURRENT = 0.5  # [m/s]
SPEED = 1.0  # [m/s] plan speed over ground
DT = 0.05  # [s] 20 Hz setpoints


def fly(waypoints: list[tuple[float, ...]], direction_deg: float, *, compensation: bool,
        t_max: float = 60.0) -> tuple[float, bool]:
    """Fly the path; return (max cross-track [m], arrived). The vehicle's through-water
    velocity follows the held setpoint u as ``v_w' = (u - v_w) / tau``, integrated exactly
    over each 50 ms step; over ground it moves with ``v_w + current``. It starts at rest in
    the water at the first waypoint. The compensation uses the true current."""
    n = len(waypoints[0])
    a = math.radians(direction_deg)
    cur = np.zeros(n)
    cur[:2] = CURRENT * math.cos(a), CURRENT * math.sin(a)
    pf = PathFollower(waypoints, SPEED)
    p = np.array(waypoints[0], dtype=float)
    v_w = np.zeros(n)
    e = math.exp(-DT / TAU)
    track = [p.copy()]
    arrived = False
    for _ in range(int(t_max / DT)):
        g = pf.command(tuple(p))
        if g.arrived:
            arrived = True
            break
        u = np.array(compensate(g.v_desired, tuple(cur), max_speed=MAX_SPEED,
                                compensation=compensation).v_plan)
        p = p + (u + cur) * DT + (v_w - u) * TAU * (1.0 - e)
        v_w = u + (v_w - u) * e
        track.append(p.copy())
    return max_cross_track(track, waypoints), arrived


@pytest.mark.parametrize("path", [L_PATH, ZIGZAG, ZIGZAG45, STAIRS, L_3D],
                         ids=["L", "zigzag90", "zigzag45", "stairs", "L3d"])
@pytest.mark.parametrize("direction_deg", [0.0, 90.0, 135.0, 180.0])
def test_closed_loop_compensated_stays_within_0_3_m(path: list, direction_deg: float) -> None:
    xte, arrived = fly(path, direction_deg, compensation=True)
    assert arrived
    assert xte <= 0.3


@pytest.mark.parametrize("path", [L_PATH, ZIGZAG], ids=["L", "zigzag90"])
@pytest.mark.parametrize("direction_deg", [0.0, 90.0, 135.0, 180.0])
def test_closed_loop_without_compensation_deviates_more(path: list, direction_deg: float) -> None:
    with_comp, _ = fly(path, direction_deg, compensation=True)
    without, _ = fly(path, direction_deg, compensation=False)
    assert without >= 0.4
    assert without >= 2.0 * with_comp


def fly_estimated(waypoints: list[tuple[float, ...]], direction_deg: float, seed: int = 0) -> float:
    """As :func:`fly`, but v_cur comes from the estimator's filter (water velocity modelled from
    the commands, navigation at 10 Hz with 0.02 m/s noise), primed by 5 s of drifting with zero
    command before the plan starts. Returns the max cross-track [m]; asserts arrival."""
    from services.estimator.filter import CurrentFilter

    rng = np.random.default_rng(seed)
    n = len(waypoints[0])
    a = math.radians(direction_deg)
    cur = np.zeros(n)
    cur[:2] = CURRENT * math.cos(a), CURRENT * math.sin(a)
    f = CurrentFilter(n, tau=TAU, max_speed=MAX_SPEED)
    e = math.exp(-DT / TAU)
    p, v_w, u, t = np.array(waypoints[0], dtype=float), np.zeros(n), np.zeros(n), 0.0
    pf = PathFollower(waypoints, SPEED)
    track = []
    for k in range(int(65.0 / DT)):
        if k >= int(5.0 / DT):  # following the plan
            if k == int(5.0 / DT):
                p = np.array(waypoints[0], dtype=float)
            track.append(p.copy())
            g = pf.command(tuple(p))
            if g.arrived:
                break
            u = np.array(compensate(g.v_desired, f.estimate(t).velocity, max_speed=MAX_SPEED).v_plan)
        p = p + (u + cur) * DT + (v_w - u) * TAU * (1.0 - e)
        v_w = u + (v_w - u) * e
        t += DT
        if k % 2:
            f.update(t, tuple(v_w + cur + rng.normal(0.0, 0.02, n)), None, tuple(u))
    assert pf.arrived
    return max_cross_track(track, waypoints)


@pytest.mark.parametrize("path", [L_PATH, ZIGZAG, STAIRS], ids=["L", "zigzag90", "stairs"])
@pytest.mark.parametrize("direction_deg", [0.0, 90.0, 135.0, 180.0])
def test_closed_loop_with_estimated_current(path: list, direction_deg: float) -> None:
    assert fly_estimated(path, direction_deg) <= 0.3


# --------------------------------------------------------------------------- over ground
def fly_over_ground(waypoints: list[tuple[float, float]], direction_deg: float, cross_gain: float,
                    t_max: float = 60.0) -> tuple[float, bool]:
    """Fly the 2D path on ArduSub GUIDED's over-ground velocity loop and SITL body (the simulator's
    ``over_ground`` vehicle, sim.hydro.ArduSubVehicle) in a 0.5 m/s current, from rest at the first
    waypoint with an empty integrator: the follower's v_d is the over-ground target, held for 50 ms.
    Returns (max cross-track [m], arrived)."""
    from sim import hydro

    a = math.radians(direction_deg)
    cur = np.array([CURRENT * math.cos(a), CURRENT * math.sin(a), 0.0])
    veh = hydro.ArduSubVehicle(hydro.HydroState.at((*waypoints[0], 2.0)))
    pf = PathFollower(waypoints, SPEED, cross_gain=cross_gain)
    track = []
    for _ in range(int(t_max / DT)):
        g = pf.command(tuple(veh.state.position[:2]))
        if g.arrived:
            break
        veh.update((*g.v_desired, 0.0), cur, DT)
        track.append(tuple(veh.state.position[:2]))
    return max_cross_track(track, waypoints), pf.arrived


@pytest.mark.parametrize(("path", "direction_deg"), [(L_PATH, 0.0), (ZIGZAG, 135.0), (STAIRS, 270.0)],
                         ids=["L-0", "zigzag90-135", "stairs-270"])
def test_cross_track_feedback_keeps_an_over_ground_vehicle_on_the_path(path: list,
                                                                       direction_deg: float) -> None:
    """The carrot alone leaves the path by 0.43-0.58 m here (the slow loop overshoots the corners);
    with 3 /s cross-track feedback (the controller's over-ground default) 0.15-0.22 m."""
    alone, arrived_alone = fly_over_ground(path, direction_deg, 0.0)
    with_fb, arrived = fly_over_ground(path, direction_deg, 3.0)
    assert arrived and arrived_alone
    assert with_fb <= 0.25
    assert alone >= 0.4  # and without it, the over-ground vehicle leaves the 0.3 m band
