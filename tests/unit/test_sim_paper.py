"""python -m sim.paper: CBNNP cells exact in every column of Tables I-IV; BNNP differs."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from sim.paper import format_table, table

ROOT = Path(__file__).resolve().parents[2]
EXPECTED = {1: "10.8995", 2: "10.8995", 3: "13.5386", 4: "13.5386"}
NCOLS = {1: 5, 2: 10, 3: 9, 4: 10}


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_cbnnp_exact_bnnp_differs(n):
    t = table(n)
    cb, bn = t["runs"]["CBNNP"], t["runs"]["BNNP"]
    assert len(cb) == len(bn) == NCOLS[n]
    assert [r.cell for r in cb] == [EXPECTED[n]] * NCOLS[n]
    assert all(r.reached and not r.collided for r in cb)
    for col, r in zip(t["columns"], bn, strict=False):
        assert r.cell != EXPECTED[n], col
        if n == 1 and col == "180":
            # a current against +x drags the vehicle inside the staircase's corner: slightly shorter track
            assert r.reached and r.length < float(EXPECTED[n])
        else:
            assert r.cell in ("C", "F", "C&F") or r.length > float(EXPECTED[n]), (col, r.cell)
    assert EXPECTED[n] in format_table(t)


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
