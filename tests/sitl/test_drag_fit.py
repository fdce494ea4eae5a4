"""The whole stack on the project's simulator, a vehicle with 30 % more drag than the estimator's thrust
model (scenarios/vehicles/drag_plus30.toml) holding station in a 0.5 m/s current: first on the thrust
model alone (the nominal drag: its error measured), then with the simulated A50 water-tracking while it
flies a leg out and back (the estimator refines the drag: status ``drag_fit`` ``in_use`` on the
horizontal axes), then holding station again with the DVL client stopped by its pid (the thrust model
again, with the fitted drag). The fitted drag's error against the true current (uuv/{v}/sim/truth) is
well below the nominal model's (docs/currents.md, "Refining the drag online").
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import pytest

from bench.support.harness import ROOT, engage_at_start, running, scenario_toml, wait_for
from protocol.net import free_port
from tests.support.current_checks import estimate_errors

pytestmark = pytest.mark.sitl

CURRENT = 0.5  # [m/s] towards 135 deg
START, LEG = [12.0, 12.0], [6.0, 18.0]  # [m]
WINDOW = 8.0  # [s] of estimates measured per phase
SETTLE = 4.0  # [s] for the filter after a change of source


def phase_error(st, what: str) -> float:
    """The median error [m/s] of the thrust model's estimates over the next WINDOW seconds, after SETTLE."""
    t0 = time.time() + SETTLE
    wait_for(lambda: time.time() > t0 + WINDOW, SETTLE + WINDOW + 10.0, f"the {what} window")
    errs = [e for e in estimate_errors(st, t0, t0 + WINDOW) if e.source == "thrust_model"]
    assert len(errs) >= 20, (what, len(errs))
    return statistics.median(e.error for e in errs)


def test_the_drag_fitted_on_the_water_track_corrects_the_thrust_model(tmp_path: Path) -> None:
    sc = tmp_path / "drag_fit.toml"
    hydro = ROOT / "scenarios" / "vehicles" / "drag_plus30.toml"
    sc.write_text(scenario_toml(size=[30, 30], obstacles=[], start=START, current_speed=CURRENT,
                                direction_deg=135.0, velocity_semantics="over_ground",
                                extra=f'[sim]\ndepth = 2.0\nseafloor_depth = 30.0\ndvl_port = {free_port()}\n'
                                      f'dvl_water_tracking = true\n').replace(
                                    "[current]", f'hydro = "{hydro}"\n\n[current]'))
    extra = {"estimator": ["--semantics", "over_ground"]}
    with running(tmp_path, sc, extra=extra) as st:
        engage_at_start(st, timeout=60.0)

        def fit() -> dict:
            s = st.query_status("estimator", timeout=2.0)
            assert s is not None
            return s.details["drag_fit"]

        wait_for(lambda: any(c.valid and c.source == "thrust_model" for c in st.rec.snapshot("current")),
                 30.0, "an estimate from the thrust model")
        nominal = phase_error(st, "nominal model")
        assert fit()["state"] == ["learning", "learning", "learning"]
        st.start("dvl")
        try:
            t_dvl = time.time()
            # one speed through the water cannot tell a drag from a constant force: a leg out and back
            n = len(st.rec.snapshot("events"))
            st.send_goal(LEG, "out")
            st.wait_event("goal_reached", "out", timeout=30.0, since=n)
            st.send_goal(START, "back")
            d = wait_for(lambda: (f := fit())["state"][:2] == ["in_use", "in_use"] and f, 60.0,
                         "the drag fit in use on both horizontal axes")
            to_in_use = time.time() - t_dvl
            st.wait_event("goal_reached", "back", timeout=30.0, since=n)
        finally:  # by pid: the water track goes stale, the thrust model is back
            assert st.stop("dvl") is not None
        fitted = phase_error(st, "fitted drag")
        after = fit()
        print(f"\ndrag fit: in use {to_in_use:.1f} s after the DVL client's start: k {d['k']} (model "
              f"{d['model_k']}), rel. s.e. {d['rel_se']}, samples {d['samples']}, spread {d['spread']}, "
              f"offset {d['offset']}, refused {d['refused']}; "
              f"thrust-model error: nominal {nominal:.3f} m/s, fitted {fitted:.3f} m/s")
    # the mismatch is there (0.10 m/s measured; 0.13-0.17 m/s on the demo mission) and the fit removes it
    # (0.001-0.01 m/s measured)
    assert nominal > 0.06, nominal
    assert fitted < 0.4 * nominal and fitted < 0.04, (nominal, fitted)
    assert after["state"][:2] == ["in_use", "in_use"]  # kept without the water track
    for j in (0, 1):  # 1.3 x the nominal drag, plus the linear drag
        assert 1.15 * d["model_k"][j] < d["k"][j] < 1.6 * d["model_k"][j], d
