"""SITL: the pilot outranks the stack (docs/faults.md, "Who commands the vehicle").

The real router, services and simulator as processes; a ground station (system 255) on the
simulator's second MAVLink endpoint (``--gcs``) plays the pilot mid-mission: MANUAL, a disarm,
and the simulator's own GCS failsafe. Each time: one ``override`` event with what happened, no
setpoint and no GUIDED or arming by the controller afterwards (the vehicle's HEARTBEATs as the
pilot sees them, and the controller's own MAVLink log, ``--tlog``), the goal suspended; ``uuv
resume`` or a new goal continues. With ``--on-override abort`` the planner ends the goal.
"""

from __future__ import annotations

import math
import os
import subprocess
import time

import pytest

from bench.support.harness import running, wait_for
from bench.support.missions import write_scenario
from protocol import keys
from sim.emulator import GCS_WARN_PERIOD
from tests.support.override import (
    HELD,
    assert_taken_over,
    controller_commands,
    cruising,
    events,
    far_goal,
    uuv,
    wait_override,
)
from tests.support.pilot import ACCEPTED, Pilot

pytestmark = pytest.mark.sitl


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pilot")
    tlog = tmp / "controller.tlog"
    with running(tmp, write_scenario(tmp, "pilot", current_speed=0.2), pilot=True,
                 extra={"controller": ["--tlog", str(tlog)]}) as st:
        st.tlog = tlog
        st.wait_vehicle_ready()
        with Pilot(st.pilot_url) as pilot:
            pilot.wait_heartbeat_state(timeout=15)
            st.pilot = pilot
            yield st


def test_the_pilot_switches_to_manual_the_goal_is_suspended_and_resumed(stack):
    st, goal_id = stack, "pilot-manual"
    n_ev = len(st.rec.snapshot("events"))
    wait = subprocess.Popen([*uuv(), "goal", *map(str, far_goal(st)), "--id", goal_id, "--wait",
                             "-e", st.endpoint, "--wait-timeout", "120"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env={**os.environ})
    try:
        st.wait_event("plan_ready", goal_id, timeout=15, since=n_ev)
        wait_for(lambda: math.hypot(*st.rec.snapshot("truth")[-1].velocity[:2]) > 0.5, 20, "cruise")
        assert st.pilot.set_mode("MANUAL") == ACCEPTED
        assert_taken_over(st, goal_id, n_ev, ("MANUAL",), True)
        out, _ = wait.communicate(timeout=20)
        assert wait.returncode == 6, out.decode(errors="replace")  # goal --wait: its own code for an override
    finally:
        if wait.poll() is None:
            wait.kill()
            wait.wait(timeout=10)
    r = subprocess.run([*uuv(), "resume", "-e", st.endpoint, "--timeout", "10"], capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "resumed" in r.stdout
    st.pilot.wait_heartbeat_state(mode="GUIDED", armed=True, timeout=15)
    st.wait_event("goal_reached", goal_id, timeout=60, since=n_ev)
    assert len(events(st, n_ev, "override")) == 1


def test_the_pilot_disarms_and_a_new_goal_replaces_the_suspended_one(stack):
    st = stack
    n_ev = len(st.rec.snapshot("events"))
    cruising(st, "pilot-disarm", n_ev)
    assert st.pilot.disarm(force=True) == ACCEPTED
    assert_taken_over(st, "pilot-disarm", n_ev, ("GUIDED",), False)
    r = subprocess.run([*uuv(), "resume", "--id", "another", "-e", st.endpoint, "--timeout", "10"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 3 and "ignored" in r.stdout, r.stdout + r.stderr  # not the suspended goal
    st.pilot.assert_held(armed=False, seconds=2.0)
    st.send_goal(far_goal(st), "after-disarm")  # an operator's new goal engages again
    st.wait_event("goal_cancelled", "pilot-disarm", timeout=10, since=n_ev)  # replaced
    st.pilot.wait_heartbeat_state(mode="GUIDED", armed=True, timeout=15)
    st.wait_event("goal_reached", "after-disarm", timeout=60, since=n_ev)


def test_the_vehicles_own_gcs_failsafe_is_an_override_with_its_reason(stack):
    st = stack
    # ArduSub says "heartbeat lost" at most every 30 s from boot (Sub::failsafe_gcs_check): a
    # failsafe earlier than that, on a fresh stack, comes without its reason
    wait_for(lambda: st.query_status("sim").details["sim_time"] > GCS_WARN_PERIOD + 1.0,
             GCS_WARN_PERIOD + 10, "the vehicle's first 30 s")
    n_ev = len(st.rec.snapshot("events"))
    cruising(st, "gcs-failsafe", n_ev)
    st.pilot.heartbeats(False)  # the ground station goes quiet: FS_GCS_ENABLE 2 disarms
    try:
        (ov,) = wait_override(st, n_ev, "gcs-failsafe", timeout=20)
        assert ov.data["armed"] is False
        assert ov.data["reason"] and "heartbeat" in ov.data["reason"].lower(), ov.data
        assert "autopilot:" in ov.message
        t0 = time.time()
        wait_for(lambda: time.time() - t0 > HELD, HELD + 2, f"{HELD:g} s of watching")
        assert all(not t.armed for t in st.rec.snapshot("truth") if t.stamp > t0)
        assert not controller_commands(st.tlog, ov.stamp, time.time())
    finally:
        st.pilot.heartbeats(True)
    r = subprocess.run([*uuv(), "resume", "--id", "gcs-failsafe", "-e", st.endpoint, "--timeout", "10"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stdout + r.stderr
    st.wait_event("goal_reached", "gcs-failsafe", timeout=60, since=n_ev)


def test_on_override_abort_ends_the_goal_with_the_planner(stack):
    st = stack
    st.stop("controller")
    st.extra["controller"] = [*st.extra["controller"], "--on-override", "abort"]
    st.start("controller")
    st.wait_alive()
    n_ev = len(st.rec.snapshot("events"))
    cruising(st, "pilot-abort", n_ev)
    assert st.pilot.set_mode("MANUAL") == ACCEPTED
    (ov,) = wait_override(st, n_ev, "pilot-abort")
    assert ov.data["action"] == "abort"
    cancelled = st.wait_event("goal_cancelled", "pilot-abort", timeout=10, since=n_ev)
    assert cancelled.source == "planner" and "override" in cancelled.message
    st.pilot.assert_held(mode="MANUAL", seconds=HELD)
    assert not controller_commands(st.tlog, ov.stamp, time.time())
    r = subprocess.run([*uuv(), "resume", "-e", st.endpoint, "--timeout", "10"], capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 3, r.stdout + r.stderr  # nothing left to resume
    st.put(keys.goal(st.vehicle), b'{"position": [%f, %f], "id": "after-abort"}' % tuple(far_goal(st)))
    st.wait_event("goal_reached", "after-abort", timeout=60, since=n_ev)
