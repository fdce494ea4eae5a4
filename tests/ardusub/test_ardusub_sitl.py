"""The stack flying ArduPilot's own ArduSub SITL firmware (``$ARDUSUB_SITL``): one SITL and one
stack for the whole module; the water current is changed at run time by PARAM_SET of
SIM_WIND_SPD/DIR. In order: the GUIDED refusal before the EKF is ready, the truth bridge,
missions around a block in still water, 0.3 and 0.5 m/s, the controller killed and restarted
mid-mission, and a ground station that comes and goes (ArduSub's GCS failsafe).

Positions on the bus are in the vehicle's local frame, where the scenario's start is (0, 0).

They rely on the planner's ``[map] origin`` (the missions and the demo plan in the shifted frame),
the controller's STATUSTEXT -> ``autopilot`` events (GUIDED refusal, GCS failsafe) and its
onboard-computer MAVLink identity (a controller that heartbeats as system 255 is a GCS to ArduSub
and keeps the GCS failsafe from firing)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest

from bench.support import missions
from bench.support.harness import (
    BOOT_SPEEDUP,
    SitlLink,
    Stack,
    ardusub_binary,
    engage_at_start,
    set_current,
    set_sim_speedup,
    to_local,
    wait_for,
)
from bench.support.vehicle_missions import fly_measured
from protocol import vehicle_session as vs
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link
from protocol.messages import Event
from protocol.scenario import load_scenario, sim_depth

BINARY = ardusub_binary()
pytestmark = [
    pytest.mark.sitl, pytest.mark.ardusub,
    pytest.mark.skipif(BINARY is None, reason="$ARDUSUB_SITL is not set (an ArduSub SITL binary; "
                                              "./waf configure --board sitl && ./waf sub)"),
]
MAX_XTRACK = 0.3  # [m] largest distance of the true track from the plan
GUIDED_REFUSED = "GUIDED requires position"


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory):
    tmp: Path = tmp_path_factory.mktemp("ardusub")
    scen = missions.write_scenario(tmp, "ardusub", current_speed=0.0)
    st = Stack(tmp, scen, sitl="ardusub", ardusub=BINARY)
    st.refusal = None  # type: ignore[attr-defined]
    try:
        st.start_all()
        st.connect()
        st.wait_alive(timeout=60)
        # ArduSub sends its STATUSTEXTs only on links it has heard from: ask once the controller's
        # link is two-way (it has read a parameter back), or its text goes to the test's link only
        wait_for(lambda: ((s := st.query_status("controller", timeout=2.0)) is not None
                          and s.details.get("preflight", {}).get("gcs_sysid") is not None),
                 60, "the controller's two-way link with ArduSub")
        st.refusal = ask_guided_too_early(st)  # type: ignore[attr-defined]
        # refused at real time; the rest of the EKF's 30-40 s at BOOT_SPEEDUP, back to 1 once engaged
        set_sim_speedup(st, BOOT_SPEEDUP)
        engage_at_start(st)
        yield st
    finally:
        st.close()
        st.stop_all()


def ask_guided_too_early(st: Stack) -> tuple[int | None, list[str]]:
    """DO_SET_MODE GUIDED from another system right after boot: ArduSub's answer (MAV_RESULT)
    and the STATUSTEXTs it sent."""
    link = SitlLink(st)
    texts: list[str] = []
    result = None
    try:
        ts, tc = link.target
        link.conn.mav.send(ml_comp.set_mode_command(ts, tc, "GUIDED"))
        deadline = time.monotonic() + 15.0  # the boot messages queued before it come first
        while time.monotonic() < deadline and (result is None or not any("GUIDED" in t for t in texts)):
            for ev in link.pump():
                if isinstance(ev, vs.StatusText):
                    texts.append(ev.text)
                elif isinstance(ev, vs.CommandAck) and ev.command == ml_link.mav2.MAV_CMD_DO_SET_MODE:
                    result = ev.result
    finally:
        link.close()
    return result, texts


def test_guided_refused_before_the_ekf_is_ready_and_the_reason_is_an_event(stack: Stack):
    result, texts = stack.refusal  # type: ignore[attr-defined]
    assert result == ml_link.mav2.MAV_RESULT_FAILED, (result, texts)
    assert any(GUIDED_REFUSED in t for t in texts), texts
    # the controller turns the vehicle's STATUSTEXT into an event of kind "autopilot"
    wait_for(lambda: any(e.kind == "autopilot" and GUIDED_REFUSED in e.message
                         for e in stack.rec.snapshot("events")), 5,
             f"an autopilot event that says {GUIDED_REFUSED!r}")


def test_truth_bridge_publishes_sitl_truth_in_the_local_frame(stack: Stack):
    status = stack.query_status("sim")
    assert status is not None and status.details["connected"] and status.details["sim_state_samples"] > 0
    truth, nav = stack.rec.snapshot("truth")[-1], stack.rec.snapshot("nav")[-1]
    assert truth.armed and truth.mode == "GUIDED" and not truth.collided
    assert math.hypot(*truth.position[:2]) < 0.5  # boots at the EKF origin = the scenario's start
    assert math.dist(truth.position[:2], nav.position[:2]) < 0.3  # EKF vs truth
    rate = len([t for t in stack.rec.snapshot("truth") if t.stamp > time.time() - 2.0]) / 2.0
    assert rate >= 15.0
    # a 2D mission flies at the scenario's [sim] depth (the controller's --depth), not where the vehicle
    # boots: at the surface ArduSub re-zeroes its depth whenever it reads above zero and the vehicle climbs
    z = status.details["position"][2]
    depth = sim_depth(load_scenario(stack.scenario))
    print(f"\ntruth z {z:+.3f} m (NED, EKF origin), nav depth {nav.depth:+.3f} m, [sim] depth {depth:g} m, "
          f"truth rate {rate:.1f} Hz")
    assert abs(z - depth) < 0.3 and abs(nav.position[2] - depth) < 0.2


# still water, then 0.3 m/s across the path, then 0.5 m/s; there and back again
CASES = [(0.0, 0.0, missions.GOAL), (0.3, 90.0, missions.START), (0.5, 135.0, missions.GOAL)]


@pytest.mark.parametrize(("speed", "direction", "goal"), CASES, ids=["still", "0.3", "0.5"])
def test_mission_around_the_block(stack: Stack, speed: float, direction: float, goal: list[float],
                                  record_property):
    set_current(stack, speed, direction)
    f = fly_measured(stack, f"mission-{speed}", to_local(stack, goal), timeout=90)
    record_property("flight", repr(f))
    print(f"\nArduSub SITL, current {speed} m/s towards {direction} deg: {f}")
    assert f.outcome == "reached", f
    assert not f.collided, f
    assert f.max_xtrack_m <= MAX_XTRACK, f


def test_killed_controller_lets_ardusub_stop_and_a_new_one_resumes(stack: Stack, record_property):
    # in still water (the numbers below are still water's); the missions before left 0.5 m/s on
    set_current(stack, 0.0, 0.0)
    goal_id = "kill-resume"
    n_ev = len(stack.rec.snapshot("events"))
    here = stack.rec.snapshot("truth")[-1].position[:2]
    goal = max((to_local(stack, g) for g in (missions.START, missions.GOAL)),
               key=lambda g: math.dist(g, here))
    stack.send_goal(goal, goal_id)
    stack.wait_event("plan_ready", goal_id, timeout=10, since=n_ev)

    def cruising() -> bool:
        t = stack.rec.snapshot("truth")
        return bool(t) and math.hypot(*t[-1].velocity[:2]) > 0.7
    wait_for(cruising, 20, "the vehicle at cruise speed")
    stack.kill("controller")
    t_kill = time.time()
    try:
        def speeds() -> list[tuple[float, float]]:
            return [(t.stamp - t_kill, math.hypot(*t.velocity[:2])) for t in stack.rec.snapshot("truth")
                    if t.stamp > t_kill]

        wait_for(lambda: time.time() > t_kill + 5.0, 10, "5 s after the kill")
        prof = speeds()
        v0 = prof[0][1]
        t_brake = next((dt for dt, v in prof if v < 0.8 * v0), math.inf)  # ArduSub zeroes the target here
        v_after = max((v for dt, v in prof if dt >= t_brake + 1.0), default=math.inf)
        record_property("brake_after_kill_s", t_brake)
        record_property("speed_1s_after_brake", v_after)
        print(f"\ncontroller killed at {v0:.2f} m/s: braking {t_brake:.2f} s after, then at most "
              f"{v_after:.2f} m/s; profile " + " ".join(f"{dt:.1f}:{v:.2f}" for dt, v in prof[::5]))
        # ArduSub flies the last setpoint until its 3 s guided timeout, then sets zero velocity
        # (the kill is up to one 50 ms setpoint period after the last setpoint). Without position
        # hold the true speed then creeps (0.17 -> 0.11 m/s over 7 s, measured in still water).
        assert 2.6 <= t_brake <= 3.6, prof
        assert v_after <= 0.3, prof
    finally:
        stack.start("controller")
    t_restart = time.time()
    ev = stack.wait_event("goal_reached", goal_id, timeout=60, since=n_ev)
    record_property("resume_s", time.time() - t_restart)
    at = [t for t in stack.rec.snapshot("truth") if t.stamp <= ev.stamp][-1]
    assert math.dist(at.position[:2], goal) < 0.6, (at.position, goal)  # really there
    assert not any(t.collided for t in stack.rec.snapshot("truth") if t.stamp > t_kill)


def test_a_ground_station_that_goes_away_triggers_the_gcs_failsafe(stack: Stack, record_property):
    wait_for(lambda: stack.rec.snapshot("truth")[-1].armed, 15, "the vehicle armed")
    gcs = SitlLink(stack, sysid=255)  # ArduSub's MAV_GCS_SYSID
    next_hb = 0.0
    last_hb = 0.0  # UNIX time of the last GCS heartbeat sent
    t_end = time.monotonic() + 3.0

    def beat() -> bool:
        nonlocal next_hb, last_hb
        if time.monotonic() >= t_end:
            return True
        if time.monotonic() >= next_hb:
            gcs.heartbeat()
            last_hb = time.time()
            next_hb = time.monotonic() + 1.0
        gcs.drain()
        return False
    try:
        wait_for(beat, 10, "three seconds of GCS heartbeats")
    finally:
        gcs.close()
    t_gone = last_hb

    def disarmed() -> float | None:
        for t in stack.rec.snapshot("truth"):
            if t.stamp > t_gone and not t.armed:
                return t.stamp - t_gone
        return None
    dt = wait_for(disarmed, 15, "ArduSub's GCS failsafe to disarm the vehicle")
    record_property("failsafe_after_s", dt)
    print(f"\nGCS failsafe disarmed {dt:.2f} s after the last GCS heartbeat")
    assert stack.procs["controller"].poll() is None  # the controller kept running (and sending)
    assert dt >= 4.9  # FS_GCS_TIMEOUT (5 s) after the last heartbeat, not before
    # The text comes with the disarm but on another path (ArduSub -> controller -> bus), which may
    # reach the recorder after the truth bridge's disarmed sample does: wait for it.

    def lost_text() -> Event | None:
        return next((e for e in stack.rec.snapshot("events") if e.kind == "autopilot"
                     and e.stamp > t_gone and "heartbeat lost" in e.message), None)
    try:
        wait_for(lost_text, 5, "the autopilot event 'heartbeat lost'")
    except AssertionError:
        evs = [e.message for e in stack.rec.snapshot("events") if e.stamp > t_gone]
        raise AssertionError(f"no 'heartbeat lost' event; events since: {evs}") from None
