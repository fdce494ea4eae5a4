"""Issue 17's degraded case on ArduPilot's own ArduSub SITL (``$ARDUSUB_SITL``) with GPS off: the demo
mission flown on EKF3 fed by the DVL client from the simulated A50, which loses bottom lock for 10 s of
sim time mid-mission (``bench/bench_dvl_gap.py``, the same flight). The DVL client announces the loss
within 1 s; the controller, whose autopilot navigates on the DVL (EK3_SRC1_POSXY/VELXY 6), holds
once it has had no valid bottom track for 1 s (``dvl_timeout``; EKF3 itself reports no usable
horizontal position only some 5 s into the gap), with the mode left GUIDED (no override, no command of
its own), then flies on once EKF3 fuses the DVL again, and the goal is reached. Measured:
docs/faults.md, "Navigation quality".
"""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.bench_dvl_gap import Flight, fly
from bench.support.harness import ardusub_binary
from protocol.messages import Event

AT, GAP = 35.0, 10.0  # [s of sim time]


def dvl(f: Flight, state: str, after: float) -> list[Event]:
    return [e for e in f.events if e.kind == "dvl" and e.data.get("state") == state and e.stamp >= after]


@pytest.mark.sitl
@pytest.mark.ardusub
@pytest.mark.skipif(ardusub_binary() is None, reason="$ARDUSUB_SITL is not set (an ArduSub SITL binary)")
def test_a_bottom_lock_gap_holds_the_vehicle_until_ekf3_fuses_the_dvl_again(tmp_path: Path) -> None:
    f = fly(tmp_path, "lock", AT, GAP)
    assert f.rc == 0 and "goal_reached: goal scenario-goal" in f.out, f.out[-3000:]
    start, end = f.wall_of(AT), f.wall_of(AT + GAP)
    assert start is not None and end is not None
    lost = dvl(f, "lock_lost", start - 0.5)
    assert lost and lost[0].stamp - start <= 1.0, (start, lost[:1])
    assert dvl(f, "lock_regained", end - 0.5)
    holds = [e for e in f.events if e.kind == "failsafe" and e.data.get("nav_quality") == "hold"]
    backs = [e for e in f.events if e.kind == "failsafe" and e.data.get("previous") == "hold"]
    assert holds and backs and start <= holds[0].stamp <= backs[0].stamp, (holds, backs)
    assert "dvl" in holds[0].data and holds[0].stamp - start <= 2.5, (start, holds[0])  # the DVL watch
    assert not [e for e in f.events if e.kind == "override"]  # ArduSub's EKF failsafe did not act
    during = [x for x in f.samples if holds[0].stamp <= x[0] <= backs[0].stamp]
    assert during and all(x[3] == "GUIDED" for x in during)  # the mode left alone
    print(f"MEASURED ArduSub lock gap: lock_lost {lost[0].stamp - start:.2f} s after the gap's start, "
          f"hold {holds[0].stamp - start:.1f} s after it for {backs[0].stamp - holds[0].stamp:.1f} s")
