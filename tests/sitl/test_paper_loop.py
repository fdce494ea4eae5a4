"""SITL: the paper's Table II, its strongest column (0.9 m/s towards 0 deg, across the diagonal path),
flown by the real stack on the simulator (``python -m bench.paper_loop --tables 2 --columns 10 --rows
CBNNP,BNNP``): CBNNP, with the estimated current compensated, arrives without collision close to its
plan; BNNP, uncompensated, does not (docs/paper.md, "In the closed loop")."""

from __future__ import annotations

import pytest

from bench.paper_loop import run_table

pytestmark = pytest.mark.sitl


def test_table2_strongest_current_cbnnp_arrives_bnnp_does_not(tmp_path):
    t = run_table(2, tmp_path, cols=[9], rows=("CBNNP", "BNNP"), log=lambda s: None,
                  flight_timeout=20.0, hold_timeout=8.0)
    assert t["columns"] == ["0.9"]
    (cb,), (bn,) = t["flights"]["CBNNP"], t["flights"]["BNNP"]
    c = cb.cell
    assert c.reached and not c.collided, c
    # the target is 0.2 m: measured 0.158-0.171 m in every 2D column of the full run, 0.166 m here on a
    # quiet machine and 0.255 m once beside the whole suite (load 6 on 2 cores); the test allows 0.3 m
    assert c.cross_track <= 0.3, f"CBNNP's true track left the plan by {c.cross_track:.3f} m"
    # the goal ends within 0.25 m of the plan's end: travelled / (planned - remaining) is the
    # measure; measured 0.990-0.999 (travelled / planned 0.967: the plan's corners are cut too)
    assert 0.98 <= c.flown_ratio <= 1.02, c
    assert 0.95 <= c.length_ratio <= 1.02, c
    b = bn.cell
    assert b.mark in ("C", "F", "C&F") or b.cross_track > c.cross_track + 0.5, b
