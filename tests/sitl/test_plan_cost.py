"""SITL on the project's simulator: a goal with ``cost = "time"`` is planned in the estimator's
CurrentEstimate and its Plan says so (cost and the current assumed); a goal without a cost is planned
by distance as before (services.planner.mission, "Planning cost")."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest

from bench.support.harness import running, scenario_toml, wait_for
from protocol import keys
from protocol.codec import encode
from protocol.messages import Goal, Plan

pytestmark = pytest.mark.sitl


def test_a_time_goal_is_planned_in_the_estimated_current(tmp_path: Path) -> None:
    scen = tmp_path / "east.toml"
    # 0.5 m/s flowing east (+y); the vehicle holds at its start while the estimate settles
    scen.write_text(scenario_toml(size=[40, 40], obstacles=[], start=[20.0, 20.0], current_speed=0.5,
                                  direction_deg=90.0))
    with running(tmp_path, scen) as st:
        st.send_goal(list(st.rec.snapshot("nav")[-1].position[:2]), "hold")
        wait_for(lambda: st.rec.snapshot("nav")[-1].armed, 30, "the vehicle engaged")
        est = wait_for(lambda: next((e for e in reversed(st.rec.snapshot("current"))
                                     if e.valid and math.hypot(*e.velocity[:2]) > 0.3), None),
                       60, "a valid current estimate near the true 0.5 m/s")
        st.put(keys.goal(st.vehicle), encode(Goal(stamp=time.time(), position=(20.0, 5.0), id="fast",
                                                  cost="time")))
        plan: Plan = wait_for(lambda: next((p for p in st.rec.snapshot("plans") if p.goal_id == "fast"),
                                           None), 30, "the time goal's plan")
        assert plan.cost == "time" and plan.current is not None
        # the current it assumed is the estimate's (which moves a little between samples)
        assert math.dist(plan.current, est.velocity[:2]) < 0.2, (plan.current, est.velocity)
        assert plan.current[1] > 0.3 and abs(plan.current[0]) < 0.2
        st.send_goal([20.0, 30.0], "short")
        plan = wait_for(lambda: next((p for p in st.rec.snapshot("plans") if p.goal_id == "short"), None),
                        30, "the distance goal's plan")
        assert plan.cost == "distance" and plan.current is None
        st.check_running()
