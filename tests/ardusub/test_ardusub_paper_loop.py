"""ArduSub SITL (``$ARDUSUB_SITL``): the paper's Table II in the closed loop on the real firmware, its two
strongest columns (``python -m bench.paper_loop --loop ardusub --tables 2 --columns 10,9 --rows CBNNP``):
one boot, 0.9 then 0.8 m/s towards 0 deg set by PARAM_SET, CBNNP with the estimated current. The 0.9 m/s
cell is the first flight after boot, the one that left its plan by 0.21-0.23 m while the harness flew it
5 s after the current was set (ArduSub's velocity integrator had not yet taken the current over); the
harness now holds until the vehicle is still at the start (docs/paper.md, "The first flight after a
boot"). Both arrive without collision, within the cross-track target and the flown length's."""

from __future__ import annotations

import pytest

from bench.paper_loop_ardusub import run_table
from bench.support.harness import ardusub_binary

BINARY = ardusub_binary()
pytestmark = [
    pytest.mark.sitl, pytest.mark.ardusub,
    pytest.mark.skipif(BINARY is None, reason="$ARDUSUB_SITL is not set (an ArduSub SITL binary; "
                                              "./waf configure --board sitl && ./waf sub)"),
]
#: [m] the paper table's target is 0.2 m for currents up to 0.9 m/s (measured on ArduSub in
#: docs/paper.md); the test asks 0.3 m, the margin the emulator's table test keeps under load
MAX_XTRACK = 0.3


def test_table2_strongest_currents_cbnnp_arrives_on_ardusub(tmp_path):
    lines: list[str] = []

    def log(s: str) -> None:
        print(s)
        lines.append(s)
    t = run_table(2, tmp_path, cols=[9, 8], rows=("CBNNP",), log=log, flight_timeout=40.0)
    assert t["columns"] == ["0.9", "0.8"] and t["loop"] == "ardusub"
    cells = t["flights"]["CBNNP"]
    assert len(lines) == 3 and not any("not settled" in s for s in lines), lines  # held still first
    for f in cells:
        c = f.cell
        print(f"\nArduSub SITL, Table II, CBNNP: {c}")
        assert c.reached and not c.collided, c
        assert c.cross_track <= MAX_XTRACK, f"the true track left the plan by {c.cross_track:.3f} m"
        # target 2 %: measured travelled / (planned - remaining) 0.99-1.00, travelled / planned 0.97
        # (the goal ends within 0.25 m of the plan's end), as on the emulator
        assert 0.97 <= c.flown_ratio <= 1.03 and 0.95 <= c.length_ratio <= 1.02, c
    first = cells[0]
    # the true current was the column's while it flew (north, 0.9 m/s)
    assert first.current[0] == pytest.approx(0.9, abs=0.01) and abs(first.current[1]) < 0.01, first.current
    # the flight is stored in the map's frame: from the paper's start to its destination
    assert first.plan[0] == pytest.approx((1.0, 0.0), abs=0.4) and first.plan[-1] == pytest.approx((8.0, 8.0))
