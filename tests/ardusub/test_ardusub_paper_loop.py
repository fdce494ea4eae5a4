"""ArduSub SITL (``$ARDUSUB_SITL``): one cell of the paper's Table II in the closed loop on the real
firmware (``python -m bench.paper_loop --loop ardusub --tables 2 --columns 10 --rows CBNNP``): the
strongest column, 0.9 m/s towards 0 deg, set by PARAM_SET after one boot; CBNNP with the estimated
current arrives without collision within the cross-track target (docs/paper.md, "On ArduSub SITL")."""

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
MAX_XTRACK = 0.2  # [m] the paper table's target for currents up to 0.9 m/s


def test_table2_strongest_current_cbnnp_arrives_on_ardusub(tmp_path):
    t = run_table(2, tmp_path, cols=[9], rows=("CBNNP",), log=print, flight_timeout=40.0,
                  hold_timeout=20.0)
    assert t["columns"] == ["0.9"] and t["loop"] == "ardusub"
    (f,) = t["flights"]["CBNNP"]
    c = f.cell
    print(f"\nArduSub SITL, Table II 0.9 m/s, CBNNP: {c}")
    assert c.reached and not c.collided, c
    assert c.cross_track <= MAX_XTRACK, f"the true track left the plan by {c.cross_track:.3f} m"
    # the true current was the column's while it flew (north, 0.9 m/s)
    assert f.current[0] == pytest.approx(0.9, abs=0.01) and abs(f.current[1]) < 0.01, f.current
    # the flight is stored in the map's frame: from the paper's start to its destination
    assert f.plan[0] == pytest.approx((1.0, 0.0), abs=0.3) and f.plan[-1] == pytest.approx((8.0, 8.0))
