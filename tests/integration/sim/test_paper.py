"""``python -m sim.paper`` as a user runs it: one table as JSON."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]

pytestmark = pytest.mark.process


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


@pytest.mark.parametrize(("args", "error"), [
    (["--loop", "sim", "--tables", "5"], "paper_loop: error: --tables '5': choose from 1..4"),
    (["--loop", "sim", "--columns", "x"], "paper_loop: error: --columns must be comma-separated numbers"),
    (["--loop", "sim", "--rows", "PID"], "paper_loop: error: --rows 'PID': choose from"),
])
def test_loop_bad_option_is_one_line(args, error):
    """``--loop sim`` runs ``python -m bench.paper_loop``; a bad option is refused before any process
    starts."""
    p = subprocess.run([sys.executable, "-m", "sim.paper", *args], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [p.stderr.strip()] and p.stderr.startswith(error), p.stderr


def test_loop_tables_from_json(tmp_path):
    """``--from-json`` prints (and draws) the tables of an earlier run without flying."""
    cell = {"mark": "10.5000", "planned": 10.88, "travelled": 10.5, "remaining": 0.24, "reached": True,
            "collided": False, "cross_track": 0.16, "time": 12.6, "energy": 8.3, "failure": None,
            "plan": [[1.0, 0.0], [8.0, 8.0]], "track": [[1.0, 0.0], [7.8, 7.9]], "collisions": [],
            "current": [0.05, 0.0]}
    runs = [{"table": 1, "header": "Direction of currents (deg)", "columns": ["0"],
             "rows": {"CBNNP": [cell], "BNNP": [{**cell, "reached": False, "mark": "F", "failure": "x"}]}}]
    (tmp_path / "t.json").write_text(json.dumps(runs))
    p = subprocess.run([sys.executable, "-m", "sim.paper", "--loop", "sim", "--from-json",
                        str(tmp_path / "t.json")], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert lines[0].startswith("TABLE I (closed loop, simulator)")
    # the travelled length is measured again from the stored track (paper_cells.track_length): its
    # one segment (1, 0) -> (7.8, 7.9) is 10.4235 m, not the stored mark
    assert lines[2].split() == ["CBNNP", "10.4235"] and lines[9].split() == ["BNNP", "F"]
    assert "CBNNP arrived without collision in 1 of 1 columns: met" in p.stdout
