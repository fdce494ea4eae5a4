"""Static checks run by the test command: ruff on the whole tree, mypy on the contract and the cores."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TYPED = [
    "protocol",
    "services/planner/api.py", "services/planner/grid.py", "services/planner/field.py",
    "services/planner/paper.py", "services/planner/smooth.py", "services/planner/mission.py",
    "services/planner/result.py", "services/planner/costs.py", "services/planner/inflate.py",
    "services/geometry.py",
    "services/controller/core.py", "services/controller/compensation.py", "services/controller/guidance.py",
    "services/controller/navquality.py",
    "services/estimator/filter.py", "services/estimator/thrust_model.py", "services/estimator/sources.py",
    "services/estimator/drag_fit.py",
    "services/dvl/core.py", "services/dvl/feed.py",
    "sim/physics.py", "sim/currents.py", "sim/current_models.py", "sim/autopilot.py", "sim/hydro.py",
    "sim/hydro_file.py",
    "sim/world.py", "sim/emulator.py", "sim/rigid_body.py", "sim/json_fdm.py", "sim/dvl.py",
    "sitl/frame.py", "sitl/wind.py", "sitl/setup.py",
    "deploy/goal_summary.py", "sim/paper_cells.py",
]
#: the contract's own pure modules (mypy checks them as part of ``protocol``); with the modules of TYPED
#: they are the pure cores that tests/test_layers.py checks
PURE_PROTOCOL = ["protocol/frames.py", "protocol/messages.py", "protocol/thrusters.py",
                 "protocol/vehicle_session.py"]


def run(*cmd: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *cmd], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


def test_ruff_clean():
    r = run("ruff", "check", "protocol", "services", "sim", "sitl", "deploy", "bench", "tests")
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]


def test_mypy_clean():
    r = run("mypy", *TYPED)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
