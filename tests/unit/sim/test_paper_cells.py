"""sim.paper_cells: one closed-loop flight's cell (marks, lengths, true cross-track, time, energy proxy)
and the table's text."""

import math
import random

import pytest

from sim.paper_cells import Cell, cell, format_table, outside, targets

PLAN = [(0.0, 0.0), (4.0, 0.0), (4.0, 3.0)]  # 7 m


def track(points, dt=0.5, water=(1.0, 0.0), hit=()):
    return [(i * dt, p, water, i in hit) for i, p in enumerate(points)]


def test_reached_without_collision_prints_the_travelled_length():
    pts = [(0.0, 0.0), (2.0, 0.1), (4.0, 0.0), (4.1, 1.5), (4.0, 2.8)]
    c = cell(PLAN, track(pts), reached=True, t_accepted=-1.0, t_end=2.5)
    assert c.planned == pytest.approx(7.0)
    assert c.mark == f"{c.travelled:.4f}"
    assert c.cross_track == pytest.approx(0.1)
    assert c.duration == pytest.approx(3.5)
    assert c.remaining == pytest.approx(0.2)
    assert c.length_ratio == pytest.approx(c.travelled / 7.0)
    assert c.flown_ratio == pytest.approx(c.travelled / 6.8)
    assert c.energy == pytest.approx(4 * 0.5)  # |v_w| = 1 m/s for 2 s


@pytest.mark.parametrize(("reached", "hit", "mark"),
                         [(True, (2,), "C"), (False, (), "F"), (False, (1,), "C&F")])
def test_marks(reached, hit, mark):
    pts = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)]
    c = cell(PLAN, track(pts, hit=hit), reached=reached, t_accepted=0.0, failure=None if reached else "x")
    assert c.mark == mark
    assert c.failure == (None if reached else "x")
    assert c.duration == pytest.approx(1.0)  # without t_end: the last sample's time


def test_leaving_the_map_fails_the_flight():
    pts = [(0.0, 0.0), (0.0, -0.6)]
    c = cell(PLAN, track(pts), reached=True, t_accepted=0.0, bounds=[(-0.5, 9.5), (-0.5, 9.5)])
    assert c.mark == "F" and c.failure == "left the map"
    assert outside((0.0, -0.6), [(-0.5, 9.5), (-0.5, 9.5)]) and not outside((0.0, 0.0), [(-0.5, 9.5)] * 2)


def test_energy_is_nan_without_water_velocities():
    c = cell(PLAN, [(0.0, (0.0, 0.0), None, False), (1.0, (1.0, 0.0), None, False)], reached=False,
             t_accepted=0.0)
    assert math.isnan(c.energy)


def test_table_text_and_targets():
    good = Cell(planned=10.0, travelled=10.1, reached=True, collided=False, cross_track=0.15, duration=12.0,
                energy=8.0, remaining=0.0)
    bad = Cell(planned=10.0, travelled=5.0, reached=False, collided=True, cross_track=1.4, duration=30.0,
               energy=4.0, failure="left the map")
    text = format_table("TABLE II (closed loop)", ["0.05", "0.9"],
                        {"CBNNP": [good, good], "BNNP": [good, bad]})
    lines = text.splitlines()
    assert lines[0] == "TABLE II (closed loop)"
    assert lines[2].split() == ["CBNNP", "10.1000", "10.1000"]
    assert "C&F" in text and "1.400" in text
    t = targets({"CBNNP": [good, good]})
    assert len(t) == 3 and not any("MISSED" in line for line in t), t
    assert "MISSED" in targets({"CBNNP": [good, bad]})[0]
    assert targets({"BNNP": [good]}) == ["no CBNNP cell run"]


def quantised(points, q=(0.0111, 0.0076, 0.01)):
    return [tuple(round(x / qk) * qk for x, qk in zip(p, q, strict=False)) for p in points]


@pytest.mark.parametrize("ndim", [2, 3])
def test_travelled_length_is_not_lengthened_by_a_quantised_truth(ndim):
    # ArduSub SITL's SIM_STATE: positions on a ~1 cm grid, 20 Hz at 0.7 m/s (3.5 cm steps, unevenly
    # spaced as its samples are) along a diagonal, and 0.3-0.6 cm of noise per axis as measured: the raw
    # polyline through them is 1.4-2 % long (in SITL flights 2.5-3.5 %), the thinned one not
    rng = random.Random(7)
    n = 400
    d = (0.7, 0.6, 0.5)[:ndim]
    u = [x / math.hypot(*d) for x in d]
    along = [0.0] + [0.035 * k + rng.uniform(-0.015, 0.015) for k in range(1, n)] + [0.035 * n]
    true = [tuple(a * x + rng.gauss(0.0, 0.003) * (0 < k < n) for x in u) for k, a in enumerate(along)]
    length = 0.035 * n
    pts = quantised(true)
    from sim.paper_cells import polyline_length, track_length
    assert polyline_length(pts) > 1.01 * length, polyline_length(pts) / length
    assert track_length(pts) == pytest.approx(length, rel=0.003)
    c = cell([true[0], true[-1]], track(pts, dt=0.05), reached=True, t_accepted=0.0)
    assert c.travelled == pytest.approx(length, rel=0.003)


def test_travelled_length_of_a_smooth_dense_track_is_its_polyline():
    # the emulator's truth: unquantised, a 90 deg turn of radius 0.5 m sampled every 1 cm
    from sim.paper_cells import polyline_length, track_length
    arc = [(0.5 * math.sin(a), 0.5 - 0.5 * math.cos(a)) for a in (k * math.pi / 2 / 80 for k in range(81))]
    pts = [(x - 1.0, 0.0) for x in (k * 0.01 for k in range(101))] + arc[1:] + \
          [(0.5, 0.5 + k * 0.01) for k in range(1, 101)]
    assert track_length(pts) == pytest.approx(polyline_length(pts), rel=0.002)
    assert track_length([]) == 0.0 and track_length([(1.0, 2.0)]) == 0.0
    assert track_length([(0.0, 0.0), (0.05, 0.0)]) == pytest.approx(0.05)  # the last point always counts
