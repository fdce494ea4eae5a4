"""The planner benchmark's own rows (bench/bench_planner.py): the arena rows compare the compiled kernels and
say so, with the default (plain) form as an informational row; the field's rows (climb from a drifted cell,
a 10-cell update against a fresh plan) carry issue 19's targets; each anchor's problem is named, and the
corner-cutting solver (the like-for-like row) solves MCP's problem.  No wall-clock value is asserted."""

from __future__ import annotations

import numpy as np
import pytest

from bench import bench_planner as bp
from services.planner import NeuralField, plan
from services.planner.field import BufferPool


def test_the_arena_rows_run_the_compiled_kernels_and_say_so():
    logs: list[str] = []
    rows = {r.what: r for r in bp.bench_arena([], 1, logs.append)}
    compiled = rows["Moving AI arena (49x49), 130 scenarios: plan() total, compiled kernels"]
    assert compiled.measured > 0 and "compile_above=0" in compiled.note
    (default,) = [r for w, r in rows.items() if "default form" in w]
    assert default.measured > 0 and "plain kernels" in default.what and "informational" in default.note
    assert float(compiled.note.split("optimal| ")[1].split()[0]) < 1e-6  # every length is the optimum


def test_the_field_rows_have_the_issue_targets():
    occ, start, goal = bp.make_map((80, 80), 1)
    rows = bp.bench_field(occ, start, goal, "80x80", 1, BufferPool(), lambda _: None)
    by = {r.what: r for r in rows}
    climb = by["re-plan from a drifted cell on a solved 80x80 field (the climb)"]
    ratio = by["ratio 10-cell update + re-plan / fresh plan() 80x80"]
    assert climb.target == "<= 1" and climb.unit == "ms" and climb.measured > 0
    assert ratio.target == "<= 0.1" and ratio.measured > 0 and "same length" in ratio.note
    lost = by["cells the 10-cell update unsettles on the solved 80x80 field"]
    again = by["cells the re-plan after the 10-cell update settles 80x80"]
    assert lost.unit == again.unit == "cells" and lost.measured >= 0 and again.measured >= 0


def test_the_corner_cutting_solver_solves_mcps_problem_and_the_planner_still_does_not_cut_corners():
    pytest.importorskip("skimage.graph")
    for shape in ((60, 60), (14, 14, 14)):
        occ, start, goal = bp.make_map(shape, 3)
        _, cut, settled = bp.time_corner_cutting(occ, start, goal, BufferPool())
        _, mcp = bp.time_mcp(occ, start, goal)
        exact = plan(occ, start, goal)
        assert cut == pytest.approx(mcp, rel=1e-9, abs=0)  # MCP's problem, to rounding
        assert exact.length > cut + 1.0  # the planner's own field keeps the corner rule
        f = NeuralField(occ, goal)
        f.path_from(start)
        assert settled < f.expanded


def test_the_rows_say_which_anchor_solves_which_problem():
    pytest.importorskip("skimage.graph")
    occ, start, goal = bp.make_map((50, 50), 0)
    mcp = next(a for a in bp.ANCHORS if a.short == "MCP")
    got = bp.bench_map(occ, start, goal, "50x50", [mcp], 1, BufferPool(), lambda _: None)
    rows = {r.what: r for r in got}
    assert rows["ratio plan() / MCP 50x50"].note == bp.CUTS
    like = rows["ratio corner-cutting solver / MCP 50x50"]
    assert like.note == "same problem: equal lengths" and like.measured > 0
    assert "cells settled against" in rows["plan()'s solver on the corner-cutting problem 50x50"].note


def test_pyastar2d_costs_a_diagonal_move_like_a_straight_one():
    pyastar2d = pytest.importorskip("pyastar2d")
    path = pyastar2d.astar_path(np.ones((20, 20), dtype=np.float32), (0, 0), (10, 0), allow_diagonal=True)
    assert len(path) == 11  # ten moves: as few as the straight line's
    assert bp.path_length(path) > 10.0 + 1e-6  # but not the straight line: its problem is the fewest moves


def test_the_large_moving_ai_map_runs_compiled_with_every_length_optimal():
    rows = {r.what: r for r in bp.bench_movingai("orz900d", [], 1, lambda _: None)}
    compiled = rows["Moving AI orz900d (1491x656), 40 scenarios: plan() total, compiled kernels"]
    assert compiled.measured > 0
    assert not [w for w in rows if "default form" in w]  # above compile_above: the default is compiled
    assert float(compiled.note.split("optimal| ")[1].split()[0]) < 1e-6
