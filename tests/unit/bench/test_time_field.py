"""bench/bench_time_field.py: the tcod anchor's edge costs are the time field's own directed costs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench import bench_time_field as b
from services.planner.costs import move_cost


@pytest.mark.parametrize("shape", [(12, 9), (6, 5, 4)])
@pytest.mark.parametrize("kind", ["uniform", "field"])
def test_tcod_edges_are_the_fields_move_times_in_integer_units(shape: tuple[int, ...], kind: str) -> None:
    rng = np.random.default_rng(1)
    occ = rng.random(shape) < 0.2
    cur = np.array([0.6] + [0.3] * (len(shape) - 1)) if kind == "uniform" \
        else rng.uniform(-0.8, 0.8, shape + (len(shape),))
    for move, w in b.tcod_time_costs(occ, cur, speed=1.0):
        length = math.sqrt(sum(m * m for m in move))
        unit = tuple(m / length for m in move)
        checked = 0
        for q in np.ndindex(*shape):
            p = tuple(a - m for a, m in zip(q, move, strict=True))
            inside = all(0 <= a < n for a, n in zip(p, shape, strict=True))
            box_free = inside and all(
                not occ[tuple(pi + (m if bit else 0) for pi, m, bit in zip(p, move, bits, strict=True))]
                for bits in np.ndindex(*(2,) * len(shape)))
            c = cur if kind == "uniform" else 0.5 * (cur[p] + cur[q]) if inside else cur[q]
            want = move_cost("time", 1.0, length, unit, tuple(float(x) for x in c)) if box_free else math.inf
            if math.isinf(want):
                assert w[q] == 0, (move, q)  # no edge
            else:
                assert w[q] == max(1, round(b.TCOD_PER_SECOND * want)), (move, q, w[q], want)
                checked += 1
        assert kind == "field" or checked > 0
