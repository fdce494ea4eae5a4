"""The demo mission on ArduPilot's own ArduSub SITL (``$ARDUSUB_SITL``) with GPS disabled, from one
command: ``deploy.launch --sitl ardusub --physics json --no-gps``. The vehicle navigates on dead
reckoning alone: the simulated A50 of ``sim.json_physics`` through the DVL client feeding EKF3 on
SERIAL1 (docs/dvl.md, "Flying without GPS"). The test watches the bus: the DVL's first report, GUIDED
engaged, the EKF's position (``uuv/{v}/nav``) against the truth (``uuv/{v}/sim/truth``) at the end.
Before the launcher waited for the EKF origin to engage it failed twice in four runs (a stall and a
collision mid-mission; docs/dvl.md, "Flying without GPS").
"""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path

import pytest

from bench.support import nogps
from bench.support.harness import ROOT, ardusub_binary
from protocol import keys
from protocol.bus import subscribe_decoded
from protocol.messages import Dvl, NavState, Truth

BINARY = ardusub_binary()
VEHICLE = "nogps1"
#: [m] the EKF's horizontal position error against the truth at arrival: measured 0.052 m after the
#: demo's 35 m (0.15 % of the distance; docs/dvl.md, "Flying without GPS"), GUIDED 5.6 s after the
#: DVL's first report; the bound is about 6 times the measurement (1 % of 35 m is 0.35 m)
EKF_ERROR_BOUND = 0.3
GUIDED_WITHIN = 30.0  # [s] of the DVL's first report (issue 17's target)


@pytest.mark.sitl
@pytest.mark.ardusub
@pytest.mark.skipif(BINARY is None, reason="$ARDUSUB_SITL is not set (an ArduSub SITL binary; "
                                           "./waf configure --board sitl && ./waf sub)")
def test_the_demo_mission_flies_without_gps_on_the_dvl(tmp_path: Path) -> None:
    lock = threading.Lock()
    first_dvl: list[float] = []
    guided: list[float] = []
    navs: list[NavState] = []
    truths: list[Truth] = []

    def on_dvl(d: Dvl) -> None:
        if not first_dvl:
            first_dvl.append(time.monotonic())

    def on_nav(n: NavState) -> None:
        navs.append(n)
        if n.armed and n.mode == "GUIDED" and not guided:
            guided.append(time.monotonic())

    with nogps.launched(VEHICLE, ROOT / "scenarios" / "demo.toml", tmp_path,
                        ("--exit-on-arrival", "--timeout", "200"), router_timeout=30.0, grace=15.0) as stack:
        proc, session = stack.proc, stack.session
        stack.subs += [subscribe_decoded(session, keys.dvl(VEHICLE), Dvl, on_dvl, lock=lock),
                       subscribe_decoded(session, keys.nav(VEHICLE), NavState, on_nav, lock=lock),
                       subscribe_decoded(session, keys.truth(VEHICLE), Truth, truths.append, lock=lock)]
        rc = proc.wait(timeout=240)
        text = (tmp_path / "launch.out").read_text(errors="replace")
        print(text[-3000:])
        with lock:  # the EKF against the truth along the flight, every 5th nav (said when it fails)
            errs = [(n.stamp, nogps.ekf_error(n, truths)[0]) for n in navs[::5]] if truths else []
        worst = max(errs, key=lambda e: e[1]) if errs else (0.0, 0.0)
        print(f"EKF error against the truth: worst {worst[1]:.3f} m at {worst[0]:.1f} ({len(errs)} samples)")
        assert rc == 0, text[-3000:]
        assert "goal_reached: goal scenario-goal" in text
        assert re.search(r"collision\s+no", text), text[-1500:]
        with lock:
            assert first_dvl and guided, (first_dvl, guided)
            took = guided[0] - first_dvl[0]
            last = navs[-1]
            err, truth = nogps.ekf_error(last, truths)
        print(f"GUIDED engaged {took:.1f} s after the DVL's first report; EKF position error at the end "
              f"{err:.3f} m (nav {last.position[:2]}, truth {truth.position[:2]}, "
              f"stamps {last.stamp - truth.stamp:+.3f} s apart)")
        assert took < GUIDED_WITHIN, took
        assert err < EKF_ERROR_BOUND, err
        controller = (tmp_path / "controller.log").read_text(errors="replace")
        assert "fusing odometry" in controller  # EKF3 on the DVL's VISION_POSITION_DELTA
        assert "autopilot: GPS" not in controller  # no GPS detected: GPS1_TYPE 0
