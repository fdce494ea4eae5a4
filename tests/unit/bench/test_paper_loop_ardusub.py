"""bench.paper_loop_ardusub's pure parts (frames, the speed the paper's columns need) and --loop ardusub's
command line and JSON (docs/paper.md, "On ArduSub SITL")."""

import json
import math

import pytest

from bench import paper_loop
from bench.paper_loop import Flight, _as_json, _from_json, geometry, table_text
from bench.paper_loop_ardusub import (
    SITL_TOP_SPEED,
    local_geometry,
    run_table,
    through_water_needed,
    to_map,
)
from sim import paper
from sim.paper_cells import Cell


def test_local_geometry_puts_the_start_at_zero_and_keeps_the_map_where_it_was():
    g = geometry(1)
    gl = local_geometry(g)
    assert gl.start == [0.0, 0.0] and gl.goal == [7.0, 8.0] and gl.origin == [-1.0, 0.0]
    # the same map, moved: every bound minus the start
    assert gl.bounds == [(lo - s, hi - s) for (lo, hi), s in zip(g.bounds, g.start, strict=True)]
    assert gl.size == g.size and gl.obstacles == g.obstacles
    assert g.start == [1.0, 0.0]  # not modified


def test_to_map_moves_plan_track_and_collisions_back_by_the_start():
    c = Cell(planned=1.0, travelled=1.0, reached=True, collided=False, cross_track=0.0, duration=1.0,
             energy=1.0)
    f = Flight(cell=c, plan=[(0.0, 0.0), (7.0, 8.0)], track=[(0.1, -0.1)], collisions=[(2.0, 2.0)],
               current=(0.1, 0.0))
    m = to_map(f, [1.0, 0.0])
    assert m.plan == [(1.0, 0.0), (8.0, 8.0)] and m.track == [(1.1, -0.1)] and m.collisions == [(3.0, 2.0)]
    assert m.cell is c and m.current == f.current


def test_the_paper_columns_stay_within_the_sitl_top_speed():
    # the hardest case: 1 m/s over ground straight into the strongest column's current
    assert through_water_needed(1.0, 0.9, 0.0, 180.0) == pytest.approx(1.9)
    assert through_water_needed(1.0, 0.0, 0.0, 45.0) == pytest.approx(1.0)
    assert through_water_needed(1.0, 0.5, 90.0, 0.0) == pytest.approx(math.hypot(1.0, 0.5))
    worst = max(through_water_needed(1.0, s, 0.0, a) for s in paper.SPEEDS for a in range(0, 360, 5))
    assert worst < SITL_TOP_SPEED


def test_run_table_refuses_a_table_that_does_not_exist(tmp_path):
    with pytest.raises(ValueError, match="table 5 does not exist"):
        run_table(5, tmp_path)


def test_local_geometry_in_3d_keeps_the_volume_below_the_start():
    g = geometry(3)
    gl = local_geometry(g)
    assert gl.start == [0.0, 0.0, 0.0] and gl.goal == [7.0, 8.0, 8.0] and gl.origin == [-1.0, 0.0, 0.0]
    assert gl.bounds[2] == (-0.5, g.size[2] - 0.5)


def test_loop_ardusub_needs_the_binary(monkeypatch, capsys):
    monkeypatch.delenv("ARDUSUB_SITL", raising=False)
    assert paper_loop.main(["--loop", "ardusub", "--tables", "1"]) == 2
    assert "ARDUSUB_SITL" in capsys.readouterr().err


def _table() -> dict[str, object]:
    header, cols = paper_loop.columns(1)
    c = Cell(planned=10.9, travelled=math.dist((1.0, 0.0), (8.0, 7.8)), reached=True, collided=False,
             cross_track=0.12, duration=15.0, energy=9.0, remaining=0.2)
    f = Flight(cell=c, plan=[(1.0, 0.0), (8.0, 8.0)], track=[(1.0, 0.0), (8.0, 7.8)], collisions=[],
               current=(0.05, 0.0))
    return {"table": 1, "header": header, "columns": [cols[0].label], "currents": [cols[0]],
            "flights": {"CBNNP": [f]}, "geometry": geometry(1), "loop": "ardusub"}


def test_an_ardusub_table_keeps_its_vehicle_through_json(tmp_path, capsys):
    t = _table()
    assert table_text(t).startswith("TABLE I (closed loop, ArduSub SITL).")
    d = json.loads(json.dumps(_as_json(t)))
    assert d["loop"] == "ardusub"
    back = _from_json(d)
    assert back["loop"] == "ardusub" and table_text(back) == table_text(t)
    # the travelled length is measured again from the stored track (paper_cells.track_length)
    d["rows"]["CBNNP"][0]["travelled"] = 11.5
    again = _from_json(d)["flights"]["CBNNP"][0].cell
    assert again.travelled == pytest.approx(math.dist((1.0, 0.0), (8.0, 7.8)))
    path = tmp_path / "t.json"
    path.write_text(json.dumps([d]))
    assert paper_loop.main(["--from-json", str(path)]) == 0
    assert "TABLE I (closed loop, ArduSub SITL)" in capsys.readouterr().out


def test_json_without_loop_is_the_simulator_and_an_unknown_loop_is_refused():
    d = _as_json(_table())
    del d["loop"]
    assert _from_json(d)["loop"] == "sim"
    d["loop"] = "boat"
    with pytest.raises(ValueError, match="boat"):
        _from_json(d)


def test_the_hold_is_settled_once_the_navigation_stays_near_the_start_and_still():
    from types import SimpleNamespace

    from bench.paper_loop_ardusub import HOLD_RADIUS, HOLD_STILL_S, hold_settled
    from bench.support.harness import Record
    from protocol.messages import NavState

    rec = Record()
    st = SimpleNamespace(rec=rec)

    def nav(t: float, x: float, v: float = 0.0) -> None:
        rec.nav.append(NavState(stamp=t, position=(x, 0.0), velocity=(v, 0.0)))
    for k in range(20):  # pushed 0.25 m off by a new current, then back to 0.12 m
        nav(100.0 + 0.1 * k, 0.25 - 0.0065 * k, -0.03)
    assert not hold_settled(st, (0.0, 0.0), 100.0)
    for k in range(int(HOLD_STILL_S * 10) + 1):  # within the radius and still for HOLD_STILL_S
        nav(102.0 + 0.1 * k, HOLD_RADIUS - 0.02)
    assert hold_settled(st, (0.0, 0.0), 100.0)
    assert not hold_settled(st, (0.0, 0.0), 103.0)  # too few samples since then
    nav(104.1, HOLD_RADIUS - 0.02, 0.2)  # moving again
    assert not hold_settled(st, (0.0, 0.0), 100.0)
