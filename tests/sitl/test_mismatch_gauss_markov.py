"""SITL: the demo mission (five blocks, (3, 3) -> (26, 26) m) in a Gauss-Markov current (mean 0.5 m/s
towards 135 deg, sigma 0.1 m/s, tau 30 s) on a vehicle with 30 % more drag than the stack's thrust
model, added mass, linear drag and a lagging thrust (scenarios/gauss_markov.toml,
scenarios/vehicles/drag_plus30.toml). The whole stack runs as processes; the vehicle arrives
without collision, near its plan, and the estimate's sigma stays honest: |error| <= 2 sigma in at
least 95 % of the 5 Hz estimates per axis although its error is larger than the nominal one (with
the estimator's defaults, which report the thrust model's systematic error).
"""

from __future__ import annotations

import math
import statistics

import pytest

from bench.support.harness import ROOT, running, wait_for
from bench.support.vehicle_missions import fly_measured

pytestmark = pytest.mark.sitl

GOAL = [26.0, 26.0]


def test_gauss_markov_current_on_a_mismatched_vehicle_arrives_with_honest_sigma(tmp_path):
    scenario = ROOT / "scenarios" / "gauss_markov.toml"
    extra = {"estimator": ["--semantics", "over_ground", "--rate", "5"]}
    with running(tmp_path, scenario, extra=extra) as st:
        st.wait_vehicle_ready()
        st.send_goal([3.0, 3.0], "hold")  # engaged at the start: the estimator sees the thrust
        def from_thrust() -> bool:
            return any(c.valid and c.source.value == "thrust_model" for c in st.rec.snapshot("current"))
        wait_for(from_thrust, 30, "an estimate from the thrust model")
        n_hold = len(st.rec.snapshot("current"))
        wait_for(lambda: len(st.rec.snapshot("current")) > n_hold + 25, 20, "5 s of estimates at the start")
        f = fly_measured(st, "gm-drag", GOAL, timeout=120)
        truth = st.rec.snapshot("truth")
        estimates = [c for c in st.rec.snapshot("current") if c.stamp >= truth[0].stamp]
        assert "gauss_markov" in st.log_text("sim") and "drag +30 %" in st.log_text("sim")
    assert f.outcome == "reached", f
    assert not f.collided
    # 0.15-0.19 m measured on an idle machine (bench/bench_mismatch.py); more when the cores are busy
    assert f.max_xtrack_m <= 0.5, f"track left the plan by {f.max_xtrack_m:.3f} m"
    # the water really moved: the true current wandered around its mean
    north = [t.current[0] for t in truth]
    assert statistics.pstdev(north) > 0.005
    inside, n = [0, 0], 0
    for c in estimates[-int(f.time_s * 5):]:  # the flight's 5 Hz estimates
        true = min(truth, key=lambda t: abs(t.stamp - c.stamp)).current
        n += 1
        for i in range(2):
            inside[i] += abs(c.velocity[i] - true[i]) <= 2.0 * c.sigma[i]
    assert n > 100
    for i in range(2):
        assert inside[i] / n >= 0.95, f"axis {i}: |error| <= 2 sigma in {inside[i] / n:.0%} of {n}"
    assert math.isfinite(f.current_error) and f.current_error < 0.25
