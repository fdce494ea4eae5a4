"""python -m sim.paper: CBNNP exact in every column of Tables I-IV; every BNNP cell longer, C, F or C&F."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim.paper import GOAL_2D, START_2D, current_2d, format_table, simulate, table

ROOT = Path(__file__).resolve().parents[2]
EXPECTED = {1: "10.8995", 2: "10.8995", 3: "13.5386", 4: "13.5386"}
NCOLS = {1: 5, 2: 10, 3: 9, 4: 10}


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_cbnnp_exact_bnnp_longer_or_fails(n):
    t = table(n)
    cb, bn = t["runs"]["CBNNP"], t["runs"]["BNNP"]
    assert len(cb) == len(bn) == NCOLS[n]
    assert [r.cell for r in cb] == [EXPECTED[n]] * NCOLS[n]
    assert all(r.reached and not r.collided for r in cb)
    for col, r in zip(t["columns"], bn, strict=True):
        assert r.cell in ("C", "F", "C&F") or r.length > float(EXPECTED[n]), (col, r.cell)
        if r.reached:
            assert np.linalg.norm(r.travelled[-1] - np.array(t["goal"])) <= 0.25, col
    assert EXPECTED[n] in format_table(t)


def test_bnnp_drift_accumulates_without_v_plan():
    """Fig. 4(a): no obstacles, no re-aiming: after each step the vehicle is off the grid by v_cur * t."""
    occ = np.zeros((10, 10), dtype=bool)
    v_cur = current_2d(90.0, 0.05)
    r = simulate(occ, START_2D, GOAL_2D, v_cur, compensate=False, max_steps=3)
    steps = np.diff(r.travelled, axis=0)
    moves = np.diff(r.planned, axis=0).astype(float)
    dts = np.linalg.norm(moves, axis=1)
    np.testing.assert_allclose(steps, moves + np.outer(dts, v_cur), atol=1e-12)
    c = simulate(occ, START_2D, GOAL_2D, v_cur, compensate=True)
    assert c.cell == "10.8995"
    np.testing.assert_array_equal(c.travelled, c.planned.astype(float))


def test_strong_currents_make_bnnp_fail():
    for n in (2, 4):
        bn = table(n)["runs"]["BNNP"]
        assert all(r.cell in ("F", "C&F") for r in bn[-3:])


def test_command_json():
    p = subprocess.run(
        [sys.executable, "-m", "sim.paper", "--table", "1", "--json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    (t,) = json.loads(p.stdout)
    assert t["table"] == 1 and t["columns"] == ["0", "45", "90", "135", "180"]
    assert t["rows"]["CBNNP"] == ["10.8995"] * 5
