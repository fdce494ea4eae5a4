"""ArduPilot's own ArduSub SITL firmware (``$ARDUSUB_SITL``) flown with position + velocity targets
(``--setpoint position_velocity``: the path's nearest point as the position of a
SET_POSITION_TARGET_LOCAL_NED, type mask 3520, the velocity as its feed-forward, which ArduSub's
GUIDED flies with ``guided_set_destination_posvel``), on the mission around the block of
tests/ardusub/test_ardusub_sitl.py in a 0.5 m/s current: it arrives, without collision, on the plan.

Positions on the bus are in the vehicle's local frame (the EKF origin's), where the scenario's start is
(0, 0): the frame ArduSub reads MAV_FRAME_LOCAL_NED positions in."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.support import missions
from bench.support.harness import (
    BOOT_SPEEDUP,
    Stack,
    ardusub_binary,
    engage_at_start,
    set_current,
    to_local,
)
from bench.support.vehicle_missions import fly_measured

BINARY = ardusub_binary()
pytestmark = [
    pytest.mark.sitl, pytest.mark.ardusub,
    pytest.mark.skipif(BINARY is None, reason="$ARDUSUB_SITL is not set (an ArduSub SITL binary; "
                                              "./waf configure --board sitl && ./waf sub)"),
]
MAX_XTRACK = 0.25  # [m] largest distance of the true track from the plan


def test_position_velocity_mission_around_the_block_in_a_current(tmp_path: Path, record_property):
    scen = missions.write_scenario(tmp_path, "posvel", current_speed=0.0)
    st = Stack(tmp_path, scen, sitl="ardusub", ardusub=BINARY, boot_speedup=BOOT_SPEEDUP)
    st.extra["controller"] = ["--setpoint", "position_velocity"]
    st.extra["sim"] = ["--no-current"]  # the current is this test's (PARAM_SET), not the scenario's
    try:
        st.start_all()
        st.connect()
        st.wait_alive(timeout=60)
        engage_at_start(st)
        assert st.query_status("controller").details["setpoint"] == "position_velocity"
        set_current(st, 0.5, 135.0)
        f = fly_measured(st, "posvel", to_local(st, missions.GOAL), timeout=90)
        record_property("flight", repr(f))
        print(f"\nArduSub SITL, position_velocity, 0.5 m/s towards 135 deg: {f}")
        assert f.outcome == "reached", f
        assert not f.collided, f
        assert f.max_xtrack_m <= MAX_XTRACK, f
        stats = st.query_status("controller").details["mavlink"]
        assert stats.get("setpoints_sent", 0) > 100 and not stats.get("setpoints_refused"), stats
    finally:
        st.close()
        st.stop_all()
