"""sim.paper_cells: one closed-loop flight's cell (marks, lengths, true cross-track, time, energy proxy)
and the table's text."""

import math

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
