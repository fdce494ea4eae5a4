"""The planner benchmark's own rows (bench/bench_planner.py): the arena rows compare the compiled kernels and
say so, with the default (plain) form as an informational row; the field's rows (climb from a drifted cell,
a 10-cell update against a fresh plan) carry issue 19's targets.  No wall-clock value is asserted."""

from __future__ import annotations

from bench import bench_planner as bp
from services.planner.field import BufferPool


def test_the_arena_rows_run_the_compiled_kernels_and_say_so():
    logs: list[str] = []
    rows = {r.what: r for r in bp.bench_arena([], 1, logs.append)}
    compiled = rows["Moving AI arena, 130 scenarios: plan() total, compiled kernels"]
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
