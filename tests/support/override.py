"""Checks shared by the override tests on both vehicles (tests/sitl/test_pilot_override.py,
tests/ardusub/test_ardusub_pilot.py; docs/faults.md, "Who commands the vehicle"): one ``override``
event, the vehicle held as the pilot or the failsafe left it, and nothing from the controller
afterwards: no setpoint, no ``engaged``, and no mode or arming command in its own MAVLink log."""

from __future__ import annotations

import math
import shutil
import sys
import time
from pathlib import Path

from bench.support.harness import Stack, to_local, wait_for
from bench.support.missions import GOAL, START
from protocol.mavlink import link as ml_link

mav2 = ml_link.mav2
ENGAGING_COMMANDS = (mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_CMD_COMPONENT_ARM_DISARM)
HELD = 5.0  # [s] the vehicle must stay as the pilot left it: longer than the controller's retries (2 s)


def uuv() -> list[str]:
    """The installed ``uuv`` console script (beside this interpreter), else ``python -m deploy.cli``."""
    script = shutil.which("uuv", path=str(Path(sys.executable).parent))
    return [script] if script else [sys.executable, "-m", "deploy.cli"]


def events(st: Stack, since: int, kind: str, goal_id: str | None = None):
    return [e for e in st.rec.snapshot("events")[since:]
            if e.kind == kind and (goal_id is None or e.goal_id == goal_id)]


def wait_override(st: Stack, since: int, goal_id: str, timeout: float = 15.0):
    """The one ``override`` event of ``goal_id`` after event ``since``; on a timeout the failure
    says what the controller published and what its status says of its authority."""
    try:
        return wait_for(lambda: events(st, since, "override", goal_id), timeout, "the override event")
    except AssertionError:
        seen = [(e.kind, e.goal_id, e.message) for e in st.rec.snapshot("events")[since:]]
        status = st.query_status("controller")
        details = status.details if status is not None else None
        auth = {k: details.get(k) for k in ("authority", "authority_goal")} if details else "no status"
        raise AssertionError(f"no override event of {goal_id} in {timeout:g} s; controller: {auth}; "
                             f"events since: {seen}") from None


def far_goal(st: Stack) -> list[float]:
    """The mission's start or goal, whichever is farther from the vehicle (in the bus's frame)."""
    here = st.rec.snapshot("nav")[-1].position[:2]
    ends = [to_local(st, g) for g in (GOAL, START)]
    return max(ends, key=lambda g: math.dist(g, here))


def cruising(st: Stack, goal_id: str, n_ev: int) -> None:
    """Send ``goal_id`` to the far end of the map and wait until the vehicle flies it: a NavState
    newer than the goal (not the one a controller published before it was restarted, which may
    show the vehicle still coasting from the last goal) shows it GUIDED, armed and cruising."""
    t_goal = time.time()
    goal = far_goal(st)
    st.send_goal(goal, goal_id)
    st.wait_event("plan_ready", goal_id, timeout=15, since=n_ev)

    def moving() -> bool:
        n = st.rec.snapshot("nav")
        if not n or n[-1].stamp <= t_goal or not n[-1].armed or n[-1].mode != "GUIDED":
            return False
        (vx, vy), (px, py) = n[-1].velocity[:2], n[-1].position[:2]
        ahead = (vx * (goal[0] - px) + vy * (goal[1] - py)) / max(1e-9, math.dist(goal, (px, py)))
        return math.hypot(vx, vy) > 0.5 and ahead > 0.2  # under way to this goal
    wait_for(moving, 20, f"the vehicle flying {goal_id}")


def controller_commands(tlog: Path, t0: float, t1: float) -> list[tuple[float, int]]:
    """(time, command) of every mode or arming command the controller sent between t0 and t1
    (UNIX [s]), read back from its .tlog."""
    conn = ml_link.mavutil.mavlink_connection(str(tlog), dialect="ardupilotmega")
    out = []
    try:
        while (m := conn.recv_match(blocking=False)) is not None:
            if m.get_type() == "BAD_DATA" or m.get_srcSystem() != ml_link.COMPANION_SYSTEM:
                continue
            t = getattr(m, "_timestamp", 0.0)
            if not t0 <= t <= t1:
                continue
            if m.get_type() == "COMMAND_LONG" and m.command in ENGAGING_COMMANDS:
                out.append((t, int(m.command)))
            elif m.get_type() == "SET_MODE":
                out.append((t, -1))
    finally:
        conn.close()
    return out


def assert_taken_over(st: Stack, goal_id: str, n_ev: int, modes: tuple[str, ...], armed: bool | None):
    """One override event (the vehicle in one of ``modes``, ``armed`` unless None), the vehicle
    held so (never GUIDED again unless GUIDED is one of ``modes``) for HELD seconds, no setpoints
    and no engaging command from the controller after the override; the event."""
    (ov,) = wait_override(st, n_ev, goal_id)
    assert ov.source == "controller" and ov.level == "warning"
    assert ov.data["mode"] in modes and ov.data["previous_mode"] == "GUIDED", ov.data
    assert armed is None or ov.data["armed"] is armed, ov.data
    assert ov.data["action"] == "suspend"
    seen = st.pilot.assert_held(mode=modes[0] if len(modes) == 1 else None, armed=armed, seconds=HELD)
    assert all(s.mode in modes for s in seen), [(s.mode, s.armed) for s in seen]
    t_end = time.time()
    assert len(events(st, n_ev, "override")) == 1  # one event, however long it lasts
    late = [sp for t, sp in st.rec.snapshot("setpoints") if t > time.monotonic() - HELD]
    assert not late, f"{len(late)} setpoints while the pilot had the vehicle"
    assert not [e for e in events(st, n_ev, "engaged") if e.stamp > ov.stamp]
    # the log does hold the controller's commands: its engagements before the override are there
    assert controller_commands(st.tlog, 0.0, ov.stamp), f"no engaging command at all in {st.tlog}"
    cmds = controller_commands(st.tlog, ov.stamp, t_end)
    assert not cmds, f"the controller sent mode/arming commands after the override: {cmds}"
    status = st.query_status("controller")
    assert status is not None and status.details["authority"] == "suspended"
    assert status.details["authority_goal"] == goal_id
    return ov
