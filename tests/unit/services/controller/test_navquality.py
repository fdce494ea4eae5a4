"""The navigation-quality speed law (services.controller.navquality) and the controller core flying
by it: literal ratios and flags, as ArduSub's EKF3 reports them in EKF_STATUS_REPORT."""

from __future__ import annotations

import math

import pytest

from protocol.messages import CurrentEstimate, Dvl, Plan
from services.controller.core import ControllerCore, ControllerSettings
from services.controller.navquality import (
    EKF_CONST_POS_MODE,
    NavQuality,
    NavQualityMonitor,
    NavQualitySettings,
    next_quality,
    position_usable,
    speed_scale,
)

GOOD = 1 | 2 | 4 | 8 | 16 | 32 | 256 | 512  # what the simulator and ArduSub on GPS report
BOOT = 1 | 2 | 4 | 32 | 128  # 167: ArduSub SITL at boot, constant-position mode
S = NavQualitySettings()


def test_flags_say_whether_the_horizontal_position_is_usable():
    assert position_usable(GOOD)
    assert not position_usable(BOOT)
    assert not position_usable(1 | 2 | 4 | 32)  # no horizontal position at all
    assert not position_usable(GOOD | EKF_CONST_POS_MODE)
    assert not position_usable(GOOD | 1024)  # uninitialised
    assert position_usable(1 | 8)  # relative only (e.g. DVL deltas without an origin)


@pytest.mark.parametrize(("ratio", "scale"),
                         [(0.0, 1.0), (0.5, 1.0), (0.65, 0.65), (0.79, 0.3 + 0.7 * 0.01 / 0.3)])
def test_the_scale_falls_linearly_from_slow_to_hold(ratio, scale):
    assert speed_scale(NavQuality.DEGRADED, ratio, S) == pytest.approx(scale)
    assert speed_scale(NavQuality.HOLD, ratio, S) == 0.0
    assert speed_scale(NavQuality.UNKNOWN, None, S) == 1.0


def test_states_with_hysteresis():
    st = NavQuality.GOOD
    seen = []
    for r in (0.1, 0.45, 0.55, 0.45, 0.79, 0.8, 0.7, 0.55, 0.5, 0.45, 0.4, 0.3):
        st = next_quality(st, r, True, S)
        seen.append(st.value)
    assert seen == ["good", "good", "degraded", "degraded", "degraded", "hold", "hold", "hold",
                    "degraded", "degraded", "good", "good"]
    assert next_quality(NavQuality.GOOD, 0.01, False, S) is NavQuality.HOLD  # the flags alone
    assert next_quality(NavQuality.HOLD, 0.01, True, S) is NavQuality.GOOD
    assert next_quality(NavQuality.HOLD, None, True, S) is NavQuality.UNKNOWN


@pytest.mark.parametrize("kw", [{"slow_ratio": 0.9}, {"good_ratio": 0.6}, {"resume_ratio": 0.8},
                                {"min_scale": 0.0}, {"min_scale": 1.5}, {"hold_ratio": math.nan},
                                {"slow_ratio": -0.1}, {"hold_ratio": True}])
def test_bad_settings_are_refused(kw):
    with pytest.raises(ValueError, match="nav "):
        NavQualitySettings(**kw)


def test_the_monitor_raises_one_notice_per_change():
    m = NavQualityMonitor()
    assert m.update((GOOD, 0.01), "g") == [] and m.state is NavQuality.GOOD
    n = m.update((GOOD, 0.6), "g")
    assert [(x.kind, x.level) for x in n] == [("warning", "warning")]
    assert m.scale == pytest.approx(0.3 + 0.7 * 2 / 3)
    assert m.update((GOOD, 0.62), "g") == []
    n = m.update((BOOT, 0.62), "g")
    assert [(x.kind, x.level) for x in n] == [("failsafe", "error")] and m.scale == 0.0
    assert n[0].data["nav_quality"] == "hold" and n[0].goal_id == "g" and "flags" in n[0].message
    n = m.update((GOOD, 0.3), "g")
    assert [(x.kind, x.level) for x in n] == [("failsafe", "info")] and m.scale == 1.0
    assert m.details()["state"] == "good" and m.details()["pos_horiz_ratio"] == 0.3
    assert m.update((GOOD, math.nan), "g") == [] and m.state is NavQuality.UNKNOWN  # not a number: no report


def plan() -> Plan:
    return Plan(stamp=1.0, goal_id="g", waypoints=((0.0, 0.0), (20.0, 0.0)), length=20.0,
                method="field", speed=1.0, seq=0)


def flying() -> ControllerCore:
    c = ControllerCore(ControllerSettings())
    c.on_estimator_presence(True)
    assert c.on_plan(plan(), 1.0)
    return c


def test_the_core_slows_holds_and_flies_on_with_the_goal_kept():
    c = flying()
    full = c.tick(1.1, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=(GOOD, 0.01))
    assert full.command is not None and full.command[0] == pytest.approx(1.0, abs=0.05)
    slow = c.tick(1.2, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=(GOOD, 0.65))
    assert slow.command is not None and slow.command[0] == pytest.approx(0.65 * full.command[0], rel=0.02)
    assert [n.kind for n in slow.notes] == ["warning"]
    hold = c.tick(1.3, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=(BOOT, 0.65))
    assert hold.command == (0.0, 0.0, 0.0) and hold.position is None  # a velocity-only hold
    assert [n.kind for n in hold.notes] == ["failsafe"] and not hold.want_engaged  # never re-engages
    assert c.plan is not None and c.plan.goal_id == "g" and c.follower is not None  # the goal kept
    still = c.tick(1.4, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=(GOOD, 0.6))
    assert still.command == (0.0, 0.0, 0.0)  # above resume_ratio: still holding
    back = c.tick(1.5, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=(GOOD, 0.2))
    assert back.command is not None and back.command[0] == pytest.approx(full.command[0], rel=1e-6)
    assert [(n.kind, n.level) for n in back.notes] == [("failsafe", "info")]


def test_no_ekf_report_costs_no_speed():
    c = flying()
    r = c.tick(1.1, (2.0, 0.0, 0.0), link_ok=True, engaged=True)
    assert r.command is not None and r.command[0] == pytest.approx(1.0, abs=0.05) and r.notes == ()
    assert c.nav.state is NavQuality.UNKNOWN


def test_a_water_relative_hold_stems_the_current():
    c = ControllerCore(ControllerSettings(semantics="water_relative"))
    c.on_estimator_presence(True)
    c.on_current(CurrentEstimate(stamp=1.0, velocity=(0.2, 0.1), sigma=(0.01, 0.01)), 1.0)
    assert c.on_plan(plan(), 1.0)
    r = c.tick(1.1, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=(BOOT, 0.0))
    assert r.command is not None and r.command[:2] == pytest.approx((-0.2, -0.1))


def dvl(valid: bool, tracking: str = "bottom") -> Dvl:
    v = (0.5, 0.0, 0.0) if valid else None
    return Dvl(stamp=0.0, tracking=tracking, valid=valid, bottom_velocity=v if tracking == "bottom" else None,
               water_velocity=v if tracking == "water" else None, fom=0.01)


def test_the_dvl_the_autopilot_navigates_on_holds_when_its_bottom_track_lapses():
    """ArduSub's EKF3 keeps a healthy ratio for seconds after its DVL aiding is gone (its position
    drifting): with external navigation the lapse itself holds, and the EKF decides the way back."""
    c = flying()
    c.external_nav = True  # EK3_SRC1_POSXY / VELXY 6, read off the vehicle
    c.on_dvl(dvl(True), 1.0)
    ok = c.tick(1.5, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=(GOOD, 0.01))
    assert ok.command is not None and ok.command[0] > 0.9 and ok.notes == ()
    c.on_dvl(dvl(False), 1.6)  # lock lost: the reports go on, without a bottom velocity
    still = c.tick(1.9, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=(GOOD, 0.01))
    assert still.command is not None and still.command[0] > 0.9  # within dvl_timeout (1 s)
    hold = c.tick(2.1, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=(GOOD, 0.01))
    assert hold.command == (0.0, 0.0, 0.0) and not hold.want_engaged
    (n,) = hold.notes
    assert n.kind == "failsafe" and n.level == "error" and "bottom track for 1.1 s" in n.message
    assert n.data["nav_quality"] == "hold" and c.plan is not None and c.follower is not None
    assert c.tick(2.2, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=(GOOD, 0.01)).notes == ()
    c.on_dvl(dvl(True), 2.3)
    drifted = c.tick(2.35, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=(GOOD, 0.7))
    assert drifted.command == (0.0, 0.0, 0.0) and drifted.notes == ()  # the EKF not settled yet
    back = c.tick(2.4, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=(GOOD, 0.2))
    assert back.command is not None and back.command[0] > 0.9
    assert [(n.kind, n.level) for n in back.notes] == [("failsafe", "info")]


def test_the_dvl_watch_needs_external_navigation_and_a_bottom_tracking_dvl():
    for external, tracking, timeout in ((False, "bottom", 1.0), (None, "bottom", 1.0),
                                        (True, "water", 1.0), (True, "bottom", 0.0)):
        c = ControllerCore(ControllerSettings(dvl_timeout=timeout))
        c.on_estimator_presence(True)
        assert c.on_plan(plan(), 1.0)
        c.external_nav = external
        c.on_dvl(dvl(False, tracking), 1.0)
        r = c.tick(5.0, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=(GOOD, 0.01))
        assert r.command is not None and r.command[0] > 0.9, (external, tracking, timeout)
    c = flying()
    c.external_nav = True  # the DVL client gone: no report at all after the last valid one
    c.on_dvl(dvl(True), 1.0)
    assert c.tick(3.0, (2.0, 0.0, 0.0), link_ok=True, engaged=True, ekf=None).command == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="dvl_timeout"):
        ControllerSettings(dvl_timeout=-1.0)
