"""SITL: slow, heading-holding work (ArduPilot #24426, #27767): a 0.1 m/s goal with a heading,
flown in MAV_FRAME_BODY_FRD on the project's over-ground (ArduSub GUIDED) vehicle in a weak
current. The vehicle turns to the goal's heading and keeps it while it creeps over, never runs
faster than the slow speed allows, stays on its path and arrives; every setpoint says the
heading it commanded."""

from __future__ import annotations

import math
import time

import pytest

from bench.support.harness import running, scenario_toml
from protocol import keys
from protocol.codec import encode
from protocol.messages import Goal

pytestmark = pytest.mark.sitl

SPEED = 0.1  # [m/s]
HEADING = 90.0  # [deg] east


def test_a_slow_goal_with_a_heading_in_body_frd(tmp_path):
    path = tmp_path / "slow.toml"
    path.write_text(scenario_toml(size=[8, 6], obstacles=[], start=[1.0, 1.0], current_speed=0.05,
                                  direction_deg=180.0, velocity_semantics="over_ground"))
    with running(tmp_path, path) as st:
        st.stop("controller")
        st.extra["controller"] = ["--frame", "body_frd", "--velocity-semantics", "over_ground"]
        st.start("controller")
        st.wait_alive()
        n_ev = len(st.rec.snapshot("events"))
        t0 = time.time()
        st.put(keys.goal(st.vehicle), encode(Goal(stamp=t0, position=(3.0, 2.0), id="slow", speed=SPEED,
                                                  heading=HEADING)))
        st.wait_event("goal_reached", "slow", timeout=90.0, since=n_ev)
        sps = [sp for _, sp in st.rec.snapshot("setpoints") if sp.goal_id == "slow"]
        assert sps and all(sp.heading == HEADING for sp in sps)
        # the first setpoint finds the vehicle where the current carried it between the plan and the
        # engagement (0.05-0.17 m, more on a busy machine); it is back on the path within a second, and
        # from then on it stays there while it creeps (0.01-0.05 m measured; a 0.8 m carrot: 0.22 m)
        assert sps[0].cross_track <= 0.3
        settled = [sp for sp in sps if sp.stamp >= sps[0].stamp + 3.0]
        assert len(settled) > 100 and max(sp.cross_track for sp in settled) <= 0.1
        truth = [t for t in st.rec.snapshot("truth") if t.stamp >= t0]
        fastest = max(math.hypot(*t.velocity[:2]) for t in truth)
        # the command is the carrot at SPEED plus a return to the path of at most SPEED (guidance item 5)
        assert fastest <= 2.0 * SPEED, f"{fastest:.3f} m/s over ground at a {SPEED} m/s goal"
        yaw = math.degrees(st.rec.snapshot("nav")[-1].attitude[2]) % 360.0
        assert abs(yaw - HEADING) <= 3.0, f"heading {yaw:.1f} deg at the goal"
        flight = time.time() - t0
        print(f"0.1 m/s goal, 2.24 m: {flight:.1f} s, fastest {fastest:.3f} m/s, "
              f"cross-track {max(sp.cross_track for sp in settled):.3f} m after 3 s, heading {yaw:.1f} deg")
