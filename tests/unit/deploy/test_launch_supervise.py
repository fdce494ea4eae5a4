"""deploy.launch_supervise: when the vehicle's current counts as on, and when the stack has failed
(a child exited, with its last line, or the deadline passed)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pytest

from deploy import procs
from deploy.launch_supervise import current_on, stack_failed
from protocol.messages import Truth
from protocol.scenario import CurrentSpec
from sim.currents import make_current


def truth(position: tuple[float, ...], current: tuple[float, ...]) -> Truth:
    return Truth(stamp=1.0, sim_time=3.0, position=position, velocity=(0.0,) * len(position),
                 current=current, collided=False, armed=True, mode="GUIDED")


def test_the_current_is_on_when_the_truth_carries_the_scenarios_within_2_cm_s():
    field = make_current(CurrentSpec(model="uniform", speed=0.3, direction_deg=90.0), 2)
    east = field.current_at((0.0, 0.0), 0.0)
    assert current_on(truth((1.0, 2.0), tuple(east)), field)
    assert current_on(truth((1.0, 2.0), (east[0] + 0.015, east[1])), field)
    assert not current_on(truth((1.0, 2.0), (0.0, 0.0)), field)  # the current not yet turned on


def test_the_current_is_compared_where_the_truth_lies_in_the_scenarios_frame():
    field = make_current(CurrentSpec(model="vortex", speed=0.3, params={"center_x": 5.0, "center_y": 5.0}), 2)
    here = tuple(field.current_at((6.0, 5.0), 3.0))
    assert current_on(truth((1.0, 0.0), here), field, origin=(5.0, 5.0))
    assert not current_on(truth((1.0, 0.0), here), field)


@pytest.mark.process
def test_a_dead_child_or_the_deadline_fails_the_stack(tmp_path: Path, capsys: pytest.CaptureFixture[str]):
    bad = procs.spawn("planner", [sys.executable, "-c", "print('planner: --scenario: no such file'); "
                                  "raise SystemExit(2)"], tmp_path / "planner.log", cwd=tmp_path, env={})
    live = procs.spawn("sim", [sys.executable, "-c", "import time; time.sleep(60)"], tmp_path / "sim.log",
                       cwd=tmp_path, env={})
    try:
        deadline = time.monotonic() + 20.0
        while bad.proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert bad.proc.returncode == 2
        assert not stack_failed([live], time.monotonic() + 60.0)
        assert stack_failed([live], time.monotonic() - 1.0)
        assert capsys.readouterr().err == "launch: timeout\n"
        assert stack_failed([live, bad], time.monotonic() + 60.0)
        log = tmp_path / "planner.log"
        assert capsys.readouterr().err == (f"launch: planner exited with code 2 (see {log})"
                                           ": planner: --scenario: no such file\n")
    finally:
        procs.stop_children([bad, live], grace=5.0)
    assert live.proc.returncode is not None and live.log.closed


def test_the_vehicle_is_still_once_near_the_hold_point_and_slow_and_the_clock_restarts_when_it_moves():
    from deploy.launch_supervise import HOLD_RADIUS, HOLD_SPEED, StillWatch
    w = StillWatch((0.0, 0.0))
    assert w.update(0.0, (0.25, 0.0), (0.0, 0.0)) == 0.0  # pushed off by a new current
    assert w.update(1.0, (0.09, 0.0), (-0.04, 0.0)) == 0.0  # back inside: the clock starts
    assert w.update(3.5, (0.08, 0.0), (-0.01, 0.0)) == pytest.approx(2.5)
    assert w.update(4.0, (0.05, 0.0), (0.0, HOLD_SPEED + 0.01)) == 0.0  # too fast: not still
    assert w.update(4.5, (0.0, HOLD_RADIUS + 0.01), (0.0, 0.0)) == 0.0  # too far
    assert w.update(5.0, (0.0, 0.0, 3.0), (0.0, 0.0, 0.0)) == 0.0  # in 2D the depth does not count
    assert w.update(6.0, (0.0, 0.0, 3.0), (0.0, 0.0, 0.0)) == pytest.approx(1.0)
    # a 2D point flown at a depth (ArduSub: the controller's --depth): diving there is not still
    from deploy.launch_supervise import HOLD_DEPTH
    d = StillWatch((0.0, 0.0), depth=2.0)
    assert d.update(0.0, (0.0, 0.0, 0.1), (0.0, 0.0, 0.0)) == 0.0  # at the surface where it booted
    assert d.update(1.0, (0.0, 0.0, 1.9), (0.0, 0.0, 0.3)) == 0.0  # nearly there, still descending
    assert d.update(2.0, (0.0, 0.0, 2.0 - HOLD_DEPTH + 0.01), (0.0, 0.0, 0.02)) == 0.0
    assert d.update(3.0, (0.0, 0.0, 2.05), (0.0, 0.0, 0.0)) == pytest.approx(1.0)
