"""The survey benchmark's drift series (bench/bench_nogps.py, drift_series): the EKF's error against the
true distance travelled, once a second of sim time."""

from __future__ import annotations

import math

import pytest

from bench.bench_nogps import drift_series
from protocol.messages import NavState, Truth


def truth(t: float, x: float) -> Truth:
    return Truth(stamp=100.0 + t, position=(x, 0.0), velocity=(0.5, 0.0), current=(0.0, 0.3),
                 collided=False, armed=True, mode="GUIDED", sim_time=t)


def nav(t: float, x: float, err: float) -> NavState:
    return NavState(stamp=100.0 + t, position=(x, err), velocity=(0.5, 0.0))


def test_the_error_grows_with_the_distance_travelled_and_pairs_the_nearest_nav_in_time() -> None:
    truths = [truth(0.1 * k, 0.05 * k) for k in range(101)]  # 10 s at 0.5 m/s, 10 Hz
    navs = [nav(0.25 * k + 0.01, 0.125 * k, 0.002 * k) for k in range(41)]  # 4 Hz, error 8 mm/s
    series = drift_series(navs, truths)
    assert [round(t, 6) for t, _, _ in series] == [float(s) for s in range(11)]
    for t, travelled, err in series:
        assert travelled == pytest.approx(0.5 * t, abs=1e-9)
        k = round((t - 0.01) / 0.25)  # the nav sample nearest t
        assert err == pytest.approx(math.hypot(0.125 * k - 0.5 * t, 0.002 * k), abs=1e-9)


def test_no_samples_no_series() -> None:
    assert drift_series([], [truth(0.0, 0.0)]) == [] and drift_series([nav(0.0, 0.0, 0.0)], []) == []
