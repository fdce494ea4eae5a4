"""Fault: the Zenoh router is SIGKILLed mid-mission and restarted on the same port.

Every client (services and this test's own session) keeps retrying its ``connect`` endpoint
every 100..500 ms (``protocol.bus.RETRY``), so all of them are back within about 1 s of the
router listening again. Meanwhile the controller keeps flying the plan it holds: MAVLink is not
routed through Zenoh.
"""

from __future__ import annotations

import math
import socket
import time

import pytest

from bench.support.harness import wait_for
from tests.faults.common import (
    SERVICES,
    assert_no_goal_lost,
    fly_to_end,
    measured,
    mission,
    running_stack,
    wait_progress,
    watch_presence,
)

pytestmark = pytest.mark.sitl

OUTAGE = 2.0  # [s] router down


def listening(port: int) -> bool:
    """Whether something accepts TCP connections on 127.0.0.1:``port``."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


def test_router_killed_and_restarted_mid_mission(tmp_path):
    with running_stack(tmp_path) as st:
        pres = watch_presence(st)
        since = mission(st, "router-fault")
        wait_progress(st, 2.0)
        truth_before = st.rec.snapshot("truth")[-1]
        st.kill("router")
        t_kill = time.monotonic()
        # no router: this session hears nothing; wait out the outage by the clock we are measuring
        wait_for(lambda: time.monotonic() - t_kill >= OUTAGE, OUTAGE + 1, "the outage")
        n_nav = len(st.rec.snapshot("nav"))
        t_start = time.monotonic()
        st.start("router")
        # the clients' reconnection is measured from when the router listens again (starting its
        # Python process and Zenoh took 1.3 s on a loaded machine, which is not the clients' doing)
        wait_for(lambda: listening(st.port), 10, "the router listening again")
        t_up = time.monotonic()
        measured("router process start -> listening", t_up - t_start)
        wait_for(lambda: len(st.rec.snapshot("nav")) > n_nav, 10, "nav after the router's return")
        t_nav = time.monotonic() - t_up
        measured("router listening -> first nav sample", t_nav)
        backs = {}
        for name in SERVICES:
            t = wait_for(lambda n=name: pres.first_put_after(n, t_start), 10, f"{name} token back")
            backs[name] = t - t_up
            measured(f"router listening -> {name} liveliness token", backs[name])
        assert t_nav <= 1.0, f"nav came back {t_nav:.2f} s after the router"
        assert max(backs.values()) <= 1.0, f"tokens back after {backs}"
        # the vehicle kept flying while the router was down (MAVLink does not need Zenoh)
        n_truth = len(st.rec.snapshot("truth"))
        wait_for(lambda: len(st.rec.snapshot("truth")) > n_truth, 5, "truth again")
        truth_after = next(t for t in st.rec.snapshot("truth") if t.stamp > truth_before.stamp + OUTAGE)
        moved = math.dist(truth_after.position[:2], truth_before.position[:2])
        dt = truth_after.stamp - truth_before.stamp
        measured("vehicle travel during the router outage", moved, "m")
        assert moved >= 0.6 * dt * 1.0, f"the vehicle moved only {moved:.2f} m in {dt:.1f} s"
        # and it stayed on its mission: the goal is reached
        fly_to_end(st, "router-fault", since, timeout=60)
        assert_no_goal_lost(st.rec.snapshot("events")[since:])
