"""The router, the planner and the field publisher (``python -m deploy.current_field``) as processes: a time
goal planned in a published jet's field crosses the jet where the distance plan rides against it, says which
field it assumed, and is faster along the true jet by a stated margin; a field that does not cover the map
and a malformed one are refused with one event each and change nothing (docs/planner.md, "A current
field")."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bench.bench_time_field import polyline_time
from bench.support.harness import ROOT, Stack, wait_for
from protocol import keys
from protocol.codec import encode
from protocol.messages import Goal, NavState, Plan

pytestmark = pytest.mark.process

N = 60  # a free N x N map of 1 m cells; the jet along -x (north) centred on y = 30 m (east)
PEAK, WIDTH = 0.9, 6.0


def jet(x: float, y: float) -> tuple[float, float]:
    return -PEAK * math.exp(-(((y - N / 2.0) / WIDTH) ** 2)), 0.0


def jet_file(path: Path, north_to: float = N) -> Path:
    """The jet as a gridded current file (.npz, u east, v north) on 2 m nodes."""
    north, east = np.arange(-2.0, north_to + 2.0, 2.0), np.arange(-2.0, N + 2.0, 2.0)
    v = np.array([[jet(x, y)[0] for y in east] for x in north])
    np.savez(path, north=north, east=east, u=np.zeros_like(v), v=v)
    return path


def publish(st: Stack, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "deploy.current_field", *args, "--wait", "--timeout", "20",
                           "--connect", st.endpoint, "--vehicle", st.vehicle], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


def plan_for(st: Stack, goal_id: str, cost: str) -> Plan:
    st.put(keys.nav(st.vehicle), encode(NavState(stamp=time.time(), position=(0.0, 0.0, 2.0),
                                                 velocity=(0.0, 0.0, 0.0))))
    st.put(keys.goal(st.vehicle), encode(Goal(stamp=time.time(), position=(N - 1.0, N - 1.0), id=goal_id,
                                              cost=cost)))
    return wait_for(lambda: next((p for p in st.rec.snapshot("plans") if p.goal_id == goal_id), None), 30,
                    f"the plan of goal {goal_id}")


def test_a_time_goal_is_planned_in_the_published_field(tmp_path: Path) -> None:
    scen = tmp_path / "open.toml"
    scen.write_text(f"[map]\nsize = [{N}, {N}]\nobstacles = []\ncell_size = 1.0\n\n"
                    "[vehicle]\nstart = [0.0, 0.0]\nspeed = 1.0\n\n"
                    "[current]\nmodel = \"uniform\"\nspeed = 0.0\n")
    st = Stack(tmp_path, scen)
    try:
        st.start("router", "planner")
        st.connect()
        st.wait_alive(("planner",))
        before = plan_for(st, "before", "time")  # no field yet: the uniform estimate (none: still water)
        assert before.cost == "time" and before.current_field is None and before.current == (0.0, 0.0)
        dist = plan_for(st, "shortest", "distance")

        r = publish(st, "--file", str(jet_file(tmp_path / "jet.npz")), "--id", "jet-forecast")
        assert r.returncode == 0, r.stderr
        assert "current field jet-forecast (forecast" not in r.stderr  # its source is the file's default
        assert "in force for time / energy goals: up to 0.900 m/s" in r.stderr, r.stderr

        fast = plan_for(st, "fast", "time")
        assert fast.cost == "time" and fast.current_field == "jet-forecast"
        assert fast.current == pytest.approx((0.0, 0.0), abs=1e-3)  # the jet's value at the start: none
        t_dist = polyline_time(np.array(dist.waypoints)[:, :2], jet, 1.0)
        t_fast = polyline_time(np.array(fast.waypoints)[:, :2], jet, 1.0)
        # measured: 98.3 s against 126.7 s for the shortest path (22 % faster); stated margin 15 %
        assert t_fast < 0.85 * t_dist, (t_fast, t_dist)
        assert polyline_time(np.array(before.waypoints)[:, :2], jet, 1.0) > 0.95 * t_dist

        # a field that stops at 30 m north does not cover the map: refused (exit 3), the jet stays in force
        n0 = len(st.rec.snapshot("events"))
        r = publish(st, "--file", str(jet_file(tmp_path / "half.npz", north_to=30.0)), "--id", "half")
        assert r.returncode == 3, r.stderr
        refused = [e for e in st.rec.snapshot("events")[n0:] if e.kind == "current_field"]
        assert len(refused) == 1 and refused[0].level == "warning" and "does not cover the map" in \
            refused[0].message and "keeps field jet-forecast" in refused[0].message
        # a malformed one: one warning, nothing changes
        st.put(keys.current_field(st.vehicle), b"\x81\xa2id\xa3bad")
        bad = wait_for(lambda: [e for e in st.rec.snapshot("events")[n0:] if e.kind == "current_field"
                                and "needs field" in e.message], 20, "the malformed field's warning")
        assert len(bad) == 1 and bad[0].level == "warning" and bad[0].data["accepted"] is False
        status = st.query_status("planner")
        assert status is not None and status.details["current_field"]["id"] == "jet-forecast"
        assert plan_for(st, "again", "time").current_field == "jet-forecast"
        st.check_running()
    finally:
        st.close()
        st.stop_all()
