"""bench.paper_loop's columns and maps: the closed-loop tables fly the currents and the maps of sim.paper."""

import numpy as np
import pytest

from bench.paper_loop import columns, geometry, write_scenario
from protocol.scenario import load_scenario
from sim import paper
from sim.currents import direction_vector


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_columns_are_the_idealised_tables_currents(n, tmp_path):
    header, cols = columns(n)
    t = paper.table(n)
    assert header == t["header"] and [c.label for c in cols] == t["columns"]
    g = geometry(n)
    for c, want in zip(cols, t["currents"], strict=True):
        got = c.speed * direction_vector(len(g.size), c.direction_deg, c.elevation_deg) \
            if len(g.size) == 3 else c.speed * direction_vector(2, c.direction_deg)
        np.testing.assert_allclose(got, want, atol=1e-12)
        sc = load_scenario(write_scenario(tmp_path, f"c{n}", g, c, compensation=False))
        assert not sc.compensation and sc.ndim == len(g.size)


def test_geometry_is_the_paper_map_in_metres():
    g2, g3 = geometry(1), geometry(3)
    assert g2.start == [1.0, 0.0] and g2.goal == [8.0, 8.0] and g2.origin is None
    assert g3.start == [1.0, 0.0, 1.0] and g3.goal == [8.0, 8.0, 9.0]  # 1 m below the surface
    assert g2.bounds == [(-0.5, 9.5), (-0.5, 9.5)]
    assert len(g2.obstacles) == int(g2.occupancy.sum())
