"""ArduSub SITL: the pilot and ArduSub's own failsafes outrank the stack (docs/faults.md, "Who
commands the vehicle").

The real firmware, with the stack's processes; a ground station (system 255, ArduSub's
MAV_GCS_SYSID) on SITL's SERIAL2 plays the pilot mid-mission: MANUAL, a disarm, then ArduSub's
GCS failsafe (the ground station goes quiet: FS_GCS_ENABLE 2 disarms) and its battery failsafe
(BATT_FS_LOW_ACT 3: SURFACE, which hands over to ALT_HOLD at the surface). Each time: one
``override`` event, the vehicle left as the pilot or the failsafe put it (never GUIDED or armed
again by the stack: the HEARTBEATs the pilot sees and the controller's own .tlog), the goal
suspended, and ``uuv resume`` flies it to the end. Failsafe triggers and timings:
bench/support/ardusub_failsafes.py.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest

from bench.support import ardusub_failsafes as fs
from bench.support import missions
from bench.support.harness import BOOT_SPEEDUP, Stack, ardusub_binary, engage_at_start
from tests.support.override import assert_taken_over, controller_commands, cruising, events, uuv
from tests.support.pilot import ACCEPTED, Pilot

BINARY = ardusub_binary()
pytestmark = [
    pytest.mark.sitl, pytest.mark.ardusub,
    pytest.mark.skipif(BINARY is None, reason="$ARDUSUB_SITL is not set (an ArduSub SITL binary; "
                                              "./waf configure --board sitl && ./waf sub)"),
]


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory):
    tmp: Path = tmp_path_factory.mktemp("ardusub-pilot")
    scen = missions.write_scenario(tmp, "ardusub", current_speed=0.0)
    st = Stack(tmp, scen, sitl="ardusub", ardusub=BINARY, pilot=True, boot_speedup=BOOT_SPEEDUP)
    st.tlog = tmp / "controller.tlog"  # type: ignore[attr-defined]
    st.extra["controller"] = ["--tlog", str(st.tlog)]  # type: ignore[attr-defined]
    try:
        st.start_all()
        st.connect()
        st.wait_alive(timeout=60)
        # engaged (booted at BOOT_SPEEDUP, then back to real time) before the pilot connects: the
        # pilot takes SERIAL2, which setting SIM_SPEEDUP back needs, and its 1 Hz heartbeats would
        # be 0.1 Hz to a SITL running 10 times faster
        engage_at_start(st)
        with Pilot(st.pilot_url) as pilot:
            pilot.wait_heartbeat_state(timeout=30)
            st.pilot = pilot  # type: ignore[attr-defined]
            yield st
    finally:
        st.close()
        st.stop_all()


def resume_and_arrive(st: Stack, goal_id: str, n_ev: int) -> None:
    r = subprocess.run([*uuv(), "resume", "--id", goal_id, "-e", st.endpoint, "--timeout", "10"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stdout + r.stderr
    st.pilot.wait_heartbeat_state(mode="GUIDED", armed=True, timeout=20)  # type: ignore[attr-defined]
    st.wait_event("goal_reached", goal_id, timeout=90, since=n_ev)


def test_the_pilot_switches_to_manual(stack: Stack):
    n_ev = len(stack.rec.snapshot("events"))
    cruising(stack, "as-manual", n_ev)
    assert stack.pilot.set_mode("MANUAL") == ACCEPTED  # type: ignore[attr-defined]
    assert_taken_over(stack, "as-manual", n_ev, ("MANUAL",), None)
    resume_and_arrive(stack, "as-manual", n_ev)


def test_the_pilot_disarms(stack: Stack):
    n_ev = len(stack.rec.snapshot("events"))
    cruising(stack, "as-disarm", n_ev)
    assert stack.pilot.disarm(force=True) == ACCEPTED  # type: ignore[attr-defined]
    assert_taken_over(stack, "as-disarm", n_ev, ("GUIDED",), False)
    resume_and_arrive(stack, "as-disarm", n_ev)


def test_ardusubs_gcs_failsafe_disarms_and_the_stack_leaves_it_disarmed(stack: Stack):
    pilot = stack.pilot  # type: ignore[attr-defined]
    n_ev = len(stack.rec.snapshot("events"))
    cruising(stack, "as-gcs", n_ev)
    pilot.heartbeats(False)  # the ground station goes quiet: FS_GCS_TIMEOUT 5 s, then disarm
    try:
        ov = assert_taken_over(stack, "as-gcs", n_ev, ("GUIDED",), False)
        print(f"\nArduSub GCS failsafe -> override, reason {ov.data['reason']!r}")
    finally:
        pilot.heartbeats(True)
    resume_and_arrive(stack, "as-gcs", n_ev)


def test_ardusubs_battery_failsafe_surfaces_and_the_stack_does_not_undo_it(stack: Stack):
    pilot = stack.pilot  # type: ignore[attr-defined]
    n_ev = len(stack.rec.snapshot("events"))
    cruising(stack, "as-battery", n_ev)
    for name, value in fs.battery_failsafe_params().items():
        pilot.set_param(name, value)
    t0 = time.time()
    fs.trigger_battery_failsafe(pilot.set_param)
    try:
        ov = assert_taken_over(stack, "as-battery", n_ev, ("SURFACE", "ALT_HOLD"), True)
        print(f"\nArduSub battery failsafe -> override {ov.stamp - t0:.2f} s after the voltage drop: "
              f"{ov.data['mode']}, reason {ov.data['reason']!r}")
        assert ov.data["reason"] and fs.BATTERY_LOW_TEXT in ov.data["reason"], ov.data
        assert "autopilot:" in ov.message
    finally:
        fs.restore_battery(pilot.set_param)
        pilot.send(fs.battery_reset_command())
    assert not controller_commands(stack.tlog, ov.stamp, time.time())  # type: ignore[attr-defined]
    resume_and_arrive(stack, "as-battery", n_ev)
    assert len(events(stack, n_ev, "override")) == 1
