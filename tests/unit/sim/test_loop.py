"""sim.loop.MavlinkVehicle: the emulator's messages go out on the links they are for, what each link
received and sent is counted, and neither a failing handler nor a failing send stops the vehicle."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from protocol.mavlink import ardusub as ml_sub
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link
from protocol.scenario import CurrentSpec
from sim.currents import make_current
from sim.emulator import ArduSub
from sim.loop import Link, MavlinkVehicle
from sim.physics import BodyState, ObstacleMap
from sim.world import World

mav2 = ml_link.mav2
GCS = ml_link.Codec(255, 190)


class FakeConn:
    """Stands in for a pymavlink connection: hands out ``inbox``, keeps what is sent."""

    def __init__(self, *inbox: Any, fail_send: bool = False) -> None:
        self.inbox = [m for msg in inbox for m in GCS.decode(GCS.encode(msg))]
        self.sent: list[Any] = []
        self.fail_send = fail_send
        self.mav = self

    def send(self, msg: Any) -> None:
        if self.fail_send:
            raise OSError("network down")
        self.sent.append(msg)

    def recv_match(self, **_kw: Any) -> Any:
        return self.inbox.pop(0) if self.inbox else None


def emulator(links: int) -> ArduSub:
    world = World(grid=ObstacleMap(np.zeros((20, 20), dtype=bool)), state=BodyState.at((5.0, 5.0)),
                  current=make_current(CurrentSpec(), 2), tau=0.3, max_speed=2.0, depth=2.0)
    return ArduSub(world, links=links)


def kinds(conn: FakeConn) -> list[str]:
    return [m.get_type() for m in conn.sent]


def test_replies_go_to_the_asking_link_news_to_every_link() -> None:
    first = FakeConn()
    second = FakeConn(ml_comp.param_request_read(1, 1, "WPNAV_ACCEL"), ml_comp.arm_command(1, 1, True))
    v = MavlinkVehicle([first, Link(second, name="gcs")], emulator(2))
    assert v.poll(0.0) == 2
    assert kinds(second) == ["PARAM_VALUE", "STATUSTEXT", "COMMAND_ACK"]
    assert kinds(first) == ["STATUSTEXT"]  # "Arming motors" to every link, the answers to the asker
    v.update(0.0)
    v.send_due(0.0)
    assert "HEARTBEAT" in kinds(first) and "HEARTBEAT" in kinds(second)
    stats = v.link_stats()
    assert [s["name"] for s in stats] == ["", "gcs"]
    assert stats[1]["received"] == 2 and stats[1]["sent"] == len(second.sent)
    assert v.stats()["sent"] == len(first.sent) + len(second.sent)
    assert v.stats()["received"] == 2  # the emulator's counts and the links' together


def test_a_failing_handler_and_a_failing_send_are_counted(monkeypatch: pytest.MonkeyPatch) -> None:
    conn = FakeConn(ml_comp.arm_command(1, 1, True), fail_send=True)
    v = MavlinkVehicle(conn, emulator(1))
    v.poll(0.0)
    assert v.emulator.armed and v.counts["send_errors"] == 2  # STATUSTEXT and COMMAND_ACK

    def fail(*_args: Any) -> None:
        raise RuntimeError("a bug in a handler")

    monkeypatch.setattr(v.emulator, "handle", fail)
    conn.inbox = GCS.decode(GCS.encode(ml_comp.ground_station_heartbeat()))
    assert v.poll(0.0) == 1
    assert v.counts["handler_errors"] == 1


def test_one_connection_per_link() -> None:
    with pytest.raises(ValueError, match="connection"):
        MavlinkVehicle([FakeConn()], emulator(2))


def test_a_late_tick_takes_queued_position_targets_one_per_period() -> None:
    from sim.loop import SimLoop

    world = World(grid=ObstacleMap(np.zeros((20, 20), dtype=bool)), state=BodyState.at((5.0, 5.0)),
                  current=make_current(CurrentSpec(), 2), depth=2.0)  # over ground: ArduSub's loop
    emu = ArduSub(world)
    emu.update(0.0)
    emu.mode, emu.armed = "GUIDED", True
    # ten targets 0.05 m apart at 1 m/s: what a 20 Hz controller sends... queued while the loop slept
    targets = [mav2.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mav2.MAV_FRAME_LOCAL_NED, ml_sub.POSITION_VELOCITY_MASK, 5.0 + 0.05 * k, 5.0, 2.0,
        1.0, 0.0, 0.0, 0, 0, 0, 0, 0) for k in range(10)]
    conn = FakeConn(targets[0])
    clock = iter([0.0, 0.02, 0.52])
    loop = SimLoop(MavlinkVehicle(conn, emu), rate_hz=50.0, clock=lambda: next(clock))
    loop.tick()  # on time: the first target
    conn.inbox = [m for msg in targets[1:] for m in GCS.decode(GCS.encode(msg))]
    loop.tick()  # 0.5 s late: 25 periods, the nine queued targets one per period
    assert loop.replays == 1 and emu.counts["position_targets"] == 10
    ahead = world.vehicle.autopilot.posvel[0][0]
    # the last target (5.45 m, taken in period 9 of 25) moved on by its velocity for the 17 periods
    # from then (twice per loop, and once more on arrival: 2.5 ms), not for the whole 0.5 s (6.45 m)
    assert ahead == pytest.approx(5.45 + 2 * 1.0 * 17 * 0.02 + 0.0025, abs=1e-6)


def test_an_overloaded_loop_slows_its_clock_instead_of_falling_further_behind() -> None:
    """A machine that gives the loop less CPU than its physics needs: every tick overruns. Each tick
    after an overrun integrates at most two periods (the rest is dropped, counted as ``slipped``),
    so no tick flies the vehicle open loop for longer and longer (0.5, 1, 1.6, 3 s before)."""
    import threading

    from sim.loop import OVERLOAD_TICKS, SimLoop

    emu = emulator(1)
    wall = [0.0]

    def clock() -> float:  # every reading of the clock finds 60 ms gone: three periods per tick
        wall[0] += 0.03
        return wall[0]

    loop = SimLoop(MavlinkVehicle(FakeConn(), emu), rate_hz=50.0, clock=clock)
    steps: list[float] = []
    last = [loop.sim_time]

    def on_tick(tk: Any) -> None:
        steps.append(tk.sim_time - last[0])
        last[0] = tk.sim_time

    loop.run(threading.Event(), on_tick=on_tick, max_ticks=2000)  # its count re-anchored when far behind
    assert steps[0] == pytest.approx(0.03)  # on time so far: all of it
    assert max(steps) <= OVERLOAD_TICKS * loop.period + 1e-9
    assert len(steps) > 100 and loop.overloaded == len(steps) - 1 and loop.stalls == 0
    # 40 ms integrated a tick, the rest of each 60-90 ms dropped: a slower clock, never a silent one
    assert loop.sim_time == pytest.approx(0.03 + 0.04 * (len(steps) - 1), abs=1e-9)
    assert loop.slipped >= 0.5 * loop.sim_time


def test_one_stall_is_integrated_whole() -> None:
    """A loop that was on time and then stalled once (the process stopped for 0.5 s) integrates
    the whole stall: the simulated clock stays equal to wall time."""
    from sim.loop import SimLoop

    emu = emulator(1)
    clock = iter([0.0, 0.02, 0.52])
    loop = SimLoop(MavlinkVehicle(FakeConn(), emu), rate_hz=50.0, clock=lambda: next(clock))
    loop.tick()
    loop.tick()
    assert loop.sim_time == pytest.approx(0.52) and loop.slipped == 0.0 and loop.overloaded == 0


def test_a_stall_inside_an_on_time_tick_is_integrated_whole() -> None:
    """The process stopped for 0.6 s while an on-time tick ran (not between ticks): that tick
    overran, but it was not late, so the loop is not behind and the next tick integrates the stall
    (before, it was dropped as overload, and position targets queued meanwhile were never replayed)."""
    import threading

    from sim.loop import SimLoop

    emu = emulator(1)
    # t0, tick 1 (on time), its deadline check (0.6 s late: stopped), the re-anchoring, tick 2
    readings = iter([0.0, 0.02, 0.62, 0.62, 0.64])
    loop = SimLoop(MavlinkVehicle(FakeConn(), emu), rate_hz=50.0, clock=lambda: next(readings))
    loop.run(threading.Event(), max_ticks=2)  # one tick: the re-anchored count ends the run
    assert loop.overruns == 1 and not loop.behind
    loop.tick()  # 0.62 s after tick 1: the whole stall
    assert loop.sim_time == pytest.approx(0.64) and loop.slipped == 0.0 and loop.overloaded == 0
