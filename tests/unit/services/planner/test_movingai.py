"""The Moving AI arena benchmark: all 130 scenario lengths match the optimum (same move rules); the large game
map orz900d: its 40 scenarios match the lengths of tcod's exact graph (tests/data/movingai/README.md)."""

import hashlib
from pathlib import Path

import pytest

from protocol.mapfile import load_map, load_scenarios
from services.planner import NeuralField, plan

BENCH = Path(__file__).resolve().parents[3] / "data" / "movingai"


def test_arena_all_scenarios():
    # deliberately no skip: the benchmark data ships with the repository (tests/data/movingai)
    assert (BENCH / "arena.map").is_file(), f"Moving AI benchmark missing at {BENCH}"
    occ = load_map(BENCH / "arena.map")
    scen = load_scenarios(BENCH / "arena.map.scen")
    assert occ.shape == (49, 49) and len(scen) == 130
    fields: dict[tuple[int, int], NeuralField] = {}
    for s in scen:
        assert (s.width, s.height) == occ.shape
        f = fields.setdefault(s.goal, NeuralField(occ, s.goal))
        r = f.path_from(s.start)
        assert r.reached, s
        assert r.length == pytest.approx(s.optimal_length, abs=1e-6), s
    s = scen[-1]
    assert plan(occ, s.start, s.goal).length == pytest.approx(s.optimal_length, abs=1e-6)


def test_orz900d_every_scenario_is_the_optimum_of_another_implementation():
    path = BENCH / "orz900d.map"
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    assert digest == "22c335cd2022f6c1be19e240bade2488f65db5b962347c64279564d840a276c8"  # Moving AI's file
    occ = load_map(path)
    scen = load_scenarios(BENCH / "orz900d.map.scen")
    assert occ.shape == (1491, 656) and int((~occ).sum()) == 96_603 and len(scen) == 40
    assert max(s.optimal_length for s in scen) > 2500  # the long corridors of a large map
    for s in scen:
        assert (s.width, s.height) == occ.shape and s.map_name == "orz900d.map"
        r = plan(occ, s.start, s.goal)
        assert r.reached, s
        assert r.length == pytest.approx(s.optimal_length, abs=1e-6), s
