"""Issue 17's degraded DVL cases on the whole stack and the project's simulator: a 60 m mission while
its simulated A50 loses bottom lock for 10 s (``[sim] dvl_lock_loss``) and, separately, has its TCP
link cut for 10 s (``[sim] dvl_link_cut``), repeated every 40 s of sim time so that a 60 s mission
holds a whole window of each. The DVL client announces each within 1 s of its start (``dvl`` events
``lock_lost`` / ``link_lost``) and its end (``lock_regained`` / ``link_restored``); the goal is
flown on and reached, never dropped, and setpoints keep flowing. The simulator navigates on its true
position (docs/faults.md, "Navigation quality"), so its EKF_STATUS_REPORT stays healthy and the
controller's navigation quality stays ``good``: the slowing and the hold are the unit tests'
(tests/unit/services/controller/test_navquality.py) and ArduSub's.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from bench.support.harness import Stack, running, scenario_toml, wait_for
from protocol.messages import Event
from protocol.net import free_port

pytestmark = pytest.mark.sitl

PERIOD = 40.0  # [s] of sim time
LOCK = (10.0, 20.0)  # [s] into each period: no bottom lock
CUT = (30.0, 40.0)  # [s] into each period: the TCP link cut
ANNOUNCED = 1.0  # [s] issue 17's target
RECONNECT = 6.0  # [s] the client's reconnection backoff reaches 5 s


def windows(w: tuple[float, float]) -> list[list[float]]:
    return [[w[0] + PERIOD * k, w[1] + PERIOD * k] for k in range(6)]


def wall_of(st: Stack, sim_t: float) -> float | None:
    """The UNIX time at which the simulator's clock read ``sim_t`` (from its Truth), or None."""
    for tr in st.rec.snapshot("truth"):
        if tr.sim_time >= sim_t:
            return tr.stamp - (tr.sim_time - sim_t)
    return None


def dvl_events(st: Stack, state: str, after: float) -> list[Event]:
    return [e for e in st.rec.snapshot("events")
            if e.kind == "dvl" and (e.data or {}).get("state") == state and e.stamp >= after]


def test_bottom_lock_gap_and_link_cut_are_announced_and_the_goal_is_reached(tmp_path: Path) -> None:
    sc = tmp_path / "dvl_degraded.toml"
    sc.write_text(scenario_toml(size=[66, 8], obstacles=[], start=[2.0, 4.0], current_speed=0.1,
                                direction_deg=90.0, speed=1.0,
                                extra=f"[sim]\ndepth = 2.0\nseafloor_depth = 6.0\ndvl_port = {free_port()}\n"
                                      f"dvl_lock_loss = {windows(LOCK)}\ndvl_link_cut = {windows(CUT)}\n"))
    with running(tmp_path, sc) as st:
        try:
            st.start("dvl")
            wait_for(lambda: dvl_events(st, "link_up", 0.0), 30.0, "the DVL client connected")
            sent = time.time()
            st.send_goal([63.0, 4.0], "survey")
            reached = st.wait_event("goal_reached", "survey", timeout=150.0)
            ends = [e for e in st.events_for("survey")
                    if e.kind in ("goal_cancelled", "no_path", "goal_rejected")]
            assert not ends, [(e.kind, e.message) for e in ends]
            assert not [e for e in st.rec.snapshot("events") if e.kind == "override"]
            moved = [e for e in st.events_for("survey") if e.kind == "plan_ready"][0].stamp
            seen = {}
            for name, (a, b), lost, back, slack in (("lock", LOCK, "lock_lost", "lock_regained", ANNOUNCED),
                                                    ("link", CUT, "link_lost", "link_restored", RECONNECT)):
                starts = [(wall_of(st, a + PERIOD * k), wall_of(st, b + PERIOD * k)) for k in range(6)]
                inside = [(s, e) for s, e in starts if s is not None and e is not None
                          and moved + 1.0 <= s and e <= reached.stamp]
                assert inside, (name, moved, reached.stamp)  # no whole window during the mission
                s, e = inside[0]
                first_lost = dvl_events(st, lost, s - 0.5)
                assert first_lost and first_lost[0].stamp - s <= ANNOUNCED, (name, s, first_lost[:1])
                first_back = dvl_events(st, back, e - 0.5)
                assert first_back and first_back[0].stamp - e <= slack, (name, e, first_back[:1])
                sps = [sp for _rx, sp in st.rec.snapshot("setpoints") if s <= sp.stamp <= e]
                assert len(sps) >= 5 * (e - s), (name, len(sps))  # flown on through it (20 Hz nominal)
                seen[name] = (round(first_lost[0].stamp - s, 2), round(first_back[0].stamp - e, 2))
            ctl = st.query_status("controller", timeout=5.0)
            assert ctl is not None
            nq = ctl.details["nav_quality"]
            assert nq["state"] == "good" and nq["pos_horiz_ratio"] is not None, nq
            print(f"MEASURED dvl degraded: (announced, back) after the window's start / end [s]: {seen}; "
                  f"goal reached {reached.stamp - sent:.1f} s after it was sent")
        finally:
            st.stop("dvl")
