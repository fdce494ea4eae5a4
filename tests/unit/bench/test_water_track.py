"""bench/bench_water_track.py's replay: a flight's NavStates through an estimator without a DVL give the
thrust model's estimate of the current (the source the same flight would have had without the water
track), at 5 Hz of the NavStates' stamps."""

from __future__ import annotations

import math

from bench.bench_water_track import RATE, replay_thrust_model
from tests.unit.services.estimator.test_service import CURRENT, fly, world_2d


def test_the_replay_estimates_the_current_from_the_thrust_model():
    navs = list(fly(world_2d(), 30.0))
    ests = replay_thrust_model(navs)
    assert abs(len(ests) - 30.0 * RATE) <= 2
    assert all(b.stamp - a.stamp >= 1.0 / RATE - 1e-6 for a, b in zip(ests, ests[1:], strict=False))
    last = ests[-1]
    assert last.valid and last.source == "thrust_model" and last.model_sigma is not None
    assert math.dist(last.velocity, CURRENT) < 0.1
