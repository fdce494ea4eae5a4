"""Structure of the planner's core: numba only with the compiled kernels, a leaf module of result types,
the caller's clock, shared geometry (the import rules of every pure core: tests/test_layers.py)."""

from __future__ import annotations

import ast
import math
import subprocess
import sys

import numpy as np
import pytest

from bench.support.harness import ROOT
from services.geometry import closest_on_polyline, polyline_distance, remaining_length


def test_grid_imports_without_numba() -> None:
    """``services.planner.grid`` (and the package, paper, smooth, the field) are pure numpy: numba is only
    loaded with the field's compiled kernels, for a map above ``compile_above`` cells."""
    code = ("import sys; import services.planner.grid, services.planner.paper, services.planner.smooth; "
            "import services.planner as p; assert 'numba' not in sys.modules, 'numba imported'; "
            "p.plan([[0, 0], [0, 0]], (0, 0), (1, 1), method='paper'); "
            "assert 'numba' not in sys.modules, 'numba imported by the paper method'; "
            "p.NeuralField([[0, 0], [0, 0]], (0, 0)).path_from((1, 1)); "
            "assert 'numba' not in sys.modules, 'numba imported by a small field'; "
            "p.plan([[0, 0], [0, 0]], (0, 0), (1, 1), compile_above=3); "
            "assert 'numba' in sys.modules; print('ok')")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_result_types_live_in_a_leaf_module() -> None:
    tree = ast.parse((ROOT / "services" / "planner" / "result.py").read_text())
    mods = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not any(m and m.startswith("services") for m in mods)
    from services.planner import api, result
    assert api.PlanResult is result.PlanResult and api.PlanningError is result.PlanningError


def test_plan_times_with_the_callers_clock() -> None:
    from services.planner import plan

    ticks = iter([10.0, 10.25])
    r = plan(np.zeros((3, 3), dtype=bool), (0, 0), (2, 2), clock=lambda: next(ticks))
    assert r.reached and r.planning_ms == pytest.approx(250.0)
    assert plan(np.zeros((3, 3), dtype=bool), (0, 0), (2, 2)).planning_ms == 0.0


def test_buffer_pool_is_owned_by_its_caller() -> None:
    from services.planner.field import BufferPool, NeuralField

    pool = BufferPool(max_sizes=1)
    f = NeuralField(np.zeros((5, 5), dtype=bool), (4, 4), pool=pool)
    bufs = f._dist
    del f
    g = NeuralField(np.zeros((5, 5), dtype=bool), (0, 0), pool=pool)
    assert g._dist is bufs  # reused
    assert g.distance((4, 4)) == pytest.approx(4 * math.sqrt(2.0))
    h = NeuralField(np.zeros((5, 5), dtype=bool), (0, 0))  # no pool: its own buffers
    assert h._dist is not bufs


def test_polyline_geometry() -> None:
    L = [(0.0, 0.0), (4.0, 0.0), (4.0, 4.0)]
    assert polyline_distance((2.0, 1.0), L) == 1.0
    assert polyline_distance((5.0, 2.0), L) == 1.0
    assert polyline_distance((-3.0, 4.0), L) == 5.0
    assert polyline_distance((1.0, 1.0), [(0.0, 0.0)]) == pytest.approx(math.sqrt(2.0))
    assert closest_on_polyline((3.0, 2.0), L) == (1.0, 1, 0.5)
    assert remaining_length((3.0, 2.0), L) == pytest.approx(1.0 + 2.0)
    assert remaining_length((0.0, -1.0), L) == pytest.approx(1.0 + 8.0)
    assert remaining_length((1.0, 1.0), [(0.0, 0.0)]) == pytest.approx(math.sqrt(2.0))
