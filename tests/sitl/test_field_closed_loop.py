"""Closed loop on the project's simulator: a jet-crossing scenario (a gridded jet, the ``grid`` model) flown
by ``deploy.launch`` with time goals, without and with ``--forecast`` (the scenario's own current published as
a CurrentField): with the field the plan crosses the jet squarely and arrives sooner (docs/planner.md, "A
current field": on a 40 m map 86.9 and 87.4 s without, 69.6 and 69.7 s with; on this test's 24 m map 72.1 s
without and 44.1 s with, at load average 13 on 2 cores)."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bench.support.harness import ROOT
from deploy.record import read_recording
from protocol.messages import Plan

pytestmark = pytest.mark.sitl

#: the map [cells of 1 m]; the jet along -x (north) at y = 20 m: its peak [m/s] and width [m]
N, PEAK, WIDTH = 24, 0.8, 2.4


def jet_scenario(tmp: Path) -> tuple[Path, Path]:
    north, east = np.arange(-2.0, N + 2.0, 2.0), np.arange(-2.0, N + 2.0, 1.0)
    v = np.array([[-PEAK * math.exp(-(((y - N / 2.0) / WIDTH) ** 2)) for y in east] for _ in north])
    np.savez(tmp / "jet.npz", north=north, east=east, u=np.zeros_like(v), v=v)
    scen = tmp / "jet.toml"
    # max_speed = speed: the vehicle cannot buy back against the jet what the plan loses in it
    scen.write_text(f"[map]\nsize = [{N}, {N}]\nobstacles = []\ncell_size = 1.0\n\n"
                    "[vehicle]\nstart = [1.0, 1.0]\nspeed = 1.0\nmax_speed = 1.0\n\n"
                    "[current]\nmodel = \"grid\"\nfile = \"jet.npz\"\n\n"
                    f"[goal]\nposition = [{N - 2}.0, {N - 2}.0]\n")
    cfg = tmp / "vehicle.toml"
    cfg.write_text('[planner]\ncost = "time"\n')  # the launcher's goal has no cost: the planner's is time
    return scen, cfg


def fly(tmp: Path, scen: Path, cfg: Path, *more: str) -> tuple[float, str, list[Plan]]:
    rec = tmp / "mission.mcap"
    p = subprocess.run([sys.executable, "-m", "deploy.launch", "--port", "0", "--scenario", str(scen),
                        "--config", str(cfg), "--exit-on-arrival", "--timeout", "300", "--record", str(rec),
                        "--log-dir", str(tmp / "logs"), *more], cwd=ROOT, capture_output=True, text=True,
                       timeout=400)
    out = p.stdout + p.stderr
    assert p.returncode == 0, out[-4000:]
    m = re.search(r"goal scenario-goal \(goal_reached\).*?\n\s+time\s+([\d.]+) s", out, re.S)
    assert m, out[-4000:]
    plans = [r.message for r in read_recording(rec) if isinstance(r.message, Plan)
             and r.message.goal_id == "scenario-goal"]
    return float(m.group(1)), out, plans


def test_a_jet_crossing_is_flown_faster_with_the_forecast_field(tmp_path: Path) -> None:
    scen, cfg = jet_scenario(tmp_path)
    (tmp_path / "without").mkdir()
    (tmp_path / "with").mkdir()
    t_without, out, plans = fly(tmp_path / "without", scen, cfg)
    assert "started forecast" not in out and plans and all(p.current_field is None for p in plans)
    assert plans[0].cost == "time"
    t_with, out, plans = fly(tmp_path / "with", scen, cfg, "--forecast")
    assert "started forecast" in out and "collision          no" in out
    assert plans[0].cost == "time" and plans[0].current_field == "forecast"
    # measured 44.1 s against 72.1 s (39 % sooner); the margin asked here: 10 %
    print(f"\njet crossing: {t_without:.1f} s without the field, {t_with:.1f} s with it")
    assert t_with < 0.9 * t_without, (t_with, t_without)
