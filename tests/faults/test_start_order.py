"""No process needs another to be up first: the stack started in reverse order (router last)
and in a random (fixed-seed) order comes up without any wait between the starts and flies a
mission. Clients wait for the router (``connect/timeout_ms`` -1), the controller waits for the
vehicle's first HEARTBEAT, the planner keeps a goal until a vehicle position arrives."""

from __future__ import annotations

import random
import time

import pytest

from tests.faults.common import ALL, assert_no_goal_lost, fly_to_end, measured, mission, running_stack

pytestmark = pytest.mark.sitl

ORDERS = {
    "reverse": tuple(reversed(ALL)),
    "seed-7": tuple(random.Random(7).sample(ALL, len(ALL))),
}


@pytest.mark.parametrize("name", list(ORDERS))
def test_any_start_order_flies_a_mission(tmp_path, name):
    order = ORDERS[name]
    t0 = time.monotonic()
    with running_stack(tmp_path, order=order) as st:
        measured(f"start {'>'.join(order)} -> all alive, nav flowing", time.monotonic() - t0)
        since = mission(st, f"order-{name}")
        fly_to_end(st, f"order-{name}", since)
        assert_no_goal_lost(st.rec.snapshot("events")[since:])
