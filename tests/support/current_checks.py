"""What the current tests on both vehicles (tests/ardusub/test_ardusub_current.py,
tests/sitl/test_current_failsafe.py) read off the bus: the current estimate against the true
current, the setpoints' speeds, the controller's failsafe events and the hold's drift."""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass

import pytest

from bench.support.harness import Stack, wait_for
from protocol.messages import Event, Setpoint
from services.controller.core import ControllerSettings


@dataclass(frozen=True, slots=True)
class EstimateError:
    stamp: float  # [s] UNIX time of the estimate
    error: float  # |estimate - true current| [m/s], horizontal
    estimate: tuple[float, ...]
    true: tuple[float, ...]
    source: str


def estimate_errors(st: Stack, t0: float, t1: float) -> list[EstimateError]:
    """Every valid CurrentEstimate stamped in [t0, t1] against the truth sample nearest before it."""
    truth = st.rec.snapshot("truth")
    out: list[EstimateError] = []
    j = 0
    for c in st.rec.snapshot("current"):
        if not (t0 <= c.stamp <= t1 and c.valid):
            continue
        while j + 1 < len(truth) and truth[j + 1].stamp <= c.stamp:
            j += 1
        if not truth or truth[j].stamp > c.stamp:
            continue
        true = tuple(truth[j].current[:2])
        est = tuple(c.velocity[:2])
        out.append(EstimateError(c.stamp, math.dist(est, true), est, true, c.source))
    return out


def true_current_off(st: Stack, t0: float, t1: float, want: tuple[float, float]) -> float:
    """The largest distance [m/s] of the true current in [t0, t1] from ``want`` (a current that
    someone set back would otherwise pass as a well estimated one)."""
    got = [t.current[:2] for t in st.rec.snapshot("truth") if t0 <= t.stamp <= t1]
    assert got, "no truth in the window"
    return max(math.dist(c, want) for c in got)


def speed(v: tuple[float, ...] | None) -> float:
    return math.hypot(*v[:2]) if v else 0.0


def setpoints_between(st: Stack, t0: float, t1: float) -> list[Setpoint]:
    return [sp for _, sp in st.rec.snapshot("setpoints") if t0 <= sp.stamp <= t1]


def failsafes(st: Stack, since: int, level: str | None = None) -> list[Event]:
    """The controller's ``failsafe`` events of the current's feasibility after event index ``since`` (of
    ``level``, if given); not the navigation-quality law's (their data name ``nav_quality``: e.g. the hold
    while the vehicle's EKF is still in its boot-time constant-position mode, and its end)."""
    return [e for e in st.rec.snapshot("events")[since:]
            if e.kind == "failsafe" and e.source == "controller" and (level is None or e.level == level)
            and "nav_quality" not in (e.data or {})]


def infeasible_failsafes(st: Stack, since: int) -> list[Event]:
    """The "current too strong" failsafes after event index ``since``."""
    return [e for e in failsafes(st, since, "error") if "current too strong" in e.message]


def drift(st: Stack, t0: float, t1: float) -> tuple[float, float]:
    """(largest distance [m] of the true position in (t0, t1] from where it was at t0, the mean
    true speed [m/s] over that window)."""
    truth = st.rec.snapshot("truth")
    before = [t for t in truth if t.stamp <= t0]
    after = [t for t in truth if t0 < t.stamp <= t1]
    assert before and after, "no truth around the window"
    p0 = before[-1].position[:2]
    worst = max(math.dist(t.position[:2], p0) for t in after)
    mean = sum(math.hypot(*t.velocity[:2]) for t in after) / len(after)
    return worst, mean


def wait_until(t: float) -> None:
    """Until UNIX time ``t`` (a deadline poll)."""
    wait_for(lambda: time.time() >= t, max(0.0, t - time.time()) + 5.0, f"UNIX time {t:.1f}")


def check_estimator_stopped_mid_mission(st: Stack, goal_id: str, goal: list[float], since: int, *,
                                        plan_speed: float, hold: float, growth: float,
                                        hold_for: float = 4.0) -> dict[str, float]:
    """Stop the estimator by its pid while ``goal_id`` is flown (the controller run with
    ``--current-hold hold --sigma-growth growth``, uncertainty gain 1), restart it after
    ``hold_for`` [s] of the controller's hold, and check: the setpoint's |v_d| follows
    ``plan_speed * max(0, 1 - max(0, sigma0 + growth * age - floor) / plan_speed)`` (floor: the
    controller's default ``--uncertainty-floor``), one hold failsafe about
    ``hold`` s after the last estimate, v_cur = 0 and the vehicle within 1 m of where it held, then
    the mission resumes and arrives within 0.6 m of ``goal``. Returns the measured numbers."""
    assert st.stop("estimator") is not None  # SIGINT by its pid; waits for the exit
    t_stop = time.time()
    last = [c for c in st.rec.snapshot("current") if c.valid][-1]
    sigma0 = math.sqrt(sum(x * x for x in last.filter_sigma))

    def held() -> list[Event]:
        return [e for e in failsafes(st, since) if "no current estimate" in e.message]
    try:
        fs = wait_for(held, hold + 5.0, "the controller's hold for an unknown current")[0]
        wait_until(fs.stamp + hold_for)
    finally:
        n = len(st.rec.snapshot("events"))
        st.start("estimator")
    t_fs = fs.stamp - last.stamp
    slowing = setpoints_between(st, t_stop + 0.3, fs.stamp - 0.1)
    assert len(slowing) >= 20, len(slowing)
    prof = [(sp.stamp - last.stamp, speed(sp.v_desired), speed(sp.v_sent)) for sp in slowing]
    floor = ControllerSettings().uncertainty_floor
    worst = max(abs(v - plan_speed * max(0.0, 1.0 - max(0.0, sigma0 + growth * age - floor) / plan_speed))
                for age, v, _ in prof)
    print(f"\nestimator stopped: hold {t_fs:.2f} s after its last estimate (sigma {sigma0:.3f}); setpoint "
          "speed (age: v_d, sent) " + " ".join(f"{a:.1f}:{v:.2f},{s:.2f}" for a, v, s in prof[::5]))
    assert worst <= 0.05, prof
    assert prof[0][1] - prof[-1][1] >= 0.5 * growth * (prof[-1][0] - prof[0][0]), prof  # it slowed down
    assert hold - 0.5 <= t_fs <= hold + 1.0, t_fs
    hold_sps = setpoints_between(st, fs.stamp + 0.2, fs.stamp + hold_for)
    assert hold_sps and all(sp.v_current == (0.0,) * len(sp.v_current) for sp in hold_sps)
    worst_hold, mean_speed = drift(st, fs.stamp, fs.stamp + hold_for)
    print(f"hold for {hold_for:g} s: largest distance from where it held {worst_hold:.2f} m, mean speed "
          f"{mean_speed:.2f} m/s; setpoint speeds "
          + " ".join(f"{speed(sp.v_sent):.2f}" for sp in hold_sps[::10]))
    assert worst_hold <= 1.0
    back = wait_for(lambda: [e for e in st.rec.snapshot("events")[n:] if "estimates are back" in e.message],
                    15, "estimates back")[0]
    ev = st.wait_event("goal_reached", goal_id, timeout=60, since=n)
    at = [t for t in st.rec.snapshot("truth") if t.stamp <= ev.stamp][-1]
    off = math.dist(at.position[:2], goal)
    print(f"estimates back -> arrival {ev.stamp - back.stamp:.1f} s, {off:.2f} m from the goal")
    assert off < 0.6
    assert len(held()) == 1
    return {"hold_after_last_estimate_s": t_fs, "slowdown_worst_error_m_s": worst, "hold_drift_m": worst_hold,
            "back_to_arrival_s": ev.stamp - back.stamp}


def check_infeasible_failsafe(st: Stack, goal_id: str, since: int, *, max_speed: float, action: str,
                              current: float, observe: float) -> tuple[Event, float]:
    """Wait for the "current too strong" failsafe of ``goal_id`` and ``observe`` [s] after it;
    check: exactly one, naming the numbers (the estimate's current across and along the path when
    it was raised, which must make the verdict and be no faster than the true ``current`` [m/s]),
    no "feasible again" while the current stays, every later Setpoint ``feasible`` False.
    Returns (the event, the end of the observation [UNIX s])."""
    fs = wait_for(lambda: infeasible_failsafes(st, since), 20, "the infeasible-current failsafe")[0]
    wait_until(fs.stamp + observe)
    t_end = time.time()
    data = fs.data
    print(f"\nfailsafe: {fs.message}")
    assert fs.goal_id == goal_id
    assert data["max_speed"] == max_speed and data["action"] == action, data
    # the numbers make the verdict (across faster than the vehicle, or pushing back harder than it
    # can go), and they are the estimate's at that moment: no more than the true current
    c, a = data["cross"], data["along"]
    assert c >= max_speed or a + math.sqrt(max(0.0, max_speed ** 2 - c ** 2)) <= 0.0, data
    assert math.hypot(c, a) <= current + 0.1, data
    said = re.search(r"across the path ([0-9.]+) m/s, along it ([+-][0-9.]+) m/s, max speed through the "
                     r"water ([0-9.]+) m/s", fs.message)
    assert said is not None, fs.message
    assert [float(x) for x in said.groups()] == pytest.approx([c, a, max_speed], abs=0.006), fs.message
    assert len(infeasible_failsafes(st, since)) == 1, [e.message for e in failsafes(st, since)]
    assert not [e for e in failsafes(st, since, "info") if e.stamp <= t_end], failsafes(st, since, "info")
    after = setpoints_between(st, fs.stamp + 0.1, t_end)
    assert len(after) >= 15 * observe and all(not sp.feasible for sp in after), len(after)
    return fs, t_end
