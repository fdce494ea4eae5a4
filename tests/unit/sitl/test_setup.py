"""sitl.frame, sitl.wind, sitl.setup: the scenario as the stack sees it on ArduSub SITL, the current
as SIM_WIND_*, SIM_STATE positions in the local frame, and the truth bridge's core (sitl.truth)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from protocol.frames import geodetic_to_ned
from protocol.scenario import parse_scenario
from sim.physics import ObstacleMap
from sitl import ArdusubError, frame
from sitl import setup as sitl_setup
from sitl import wind as sitl_wind
from sitl.truth import TruthCore
from sitl.wind import WIND_PARAMS

RAW = {
    "map": {"size": [10, 8], "obstacles": [[4, 1]], "cell_size": 1.0},
    "vehicle": {"start": [2.0, 1.5], "speed": 1.0},
    "current": {"model": "uniform", "speed": 0.3, "direction_deg": 90.0},
    "goal": {"position": [8.0, 6.0]},
}


def test_shift_puts_the_start_at_local_zero_and_moves_origin_and_goal():
    out = frame.shift_scenario(RAW)
    assert out["vehicle"]["start"] == [0.0, 0.0]
    assert out["map"]["origin"] == [-2.0, -1.5]
    assert out["goal"]["position"] == [6.0, 4.5]
    assert RAW["vehicle"]["start"] == [2.0, 1.5] and "origin" not in RAW["map"]  # pure
    # a point keeps its cell: map position = local - origin'
    local_goal = np.array(out["goal"]["position"])
    assert list(local_goal - np.array(out["map"]["origin"])) == RAW["goal"]["position"]


def test_shift_keeps_an_existing_origin_and_3d():
    raw = {"map": {"size": [4, 4, 4], "origin": [10.0, -5.0, 1.0]}, "vehicle": {"start": [1.0, 2.0, 3.0]},
           "goal": {"position": [3.0, 3.0, 2.0]}}
    out = frame.shift_scenario(raw)
    assert out["map"]["origin"] == [9.0, -7.0, -2.0]
    assert out["vehicle"]["start"] == [0.0, 0.0, 0.0]
    assert out["goal"]["position"] == [2.0, 1.0, -1.0]


def test_shift_makes_a_relative_map_file_absolute(tmp_path: Path):
    raw = {"map": {"file": "../maps/demo.npy"}, "vehicle": {"start": [3.0, 3.0]}}
    out = frame.shift_scenario(raw, base=tmp_path / "scenarios")
    assert Path(out["map"]["file"]).is_absolute()
    assert Path(out["map"]["file"]) == (tmp_path / "maps" / "demo.npy").resolve()


def test_derived_scenario_round_trips_through_toml(tmp_path: Path):
    setup = sitl_setup.prepare(RAW, None, tmp_path, instance=7, name="t")
    from protocol.tomlfile import tomllib

    doc = tomllib.loads(setup.scenario.read_text())
    sc = parse_scenario(doc)
    assert sc.start == (0.0, 0.0) and sc.goal == (6.0, 4.5)
    assert doc["map"]["origin"] == [-2.0, -1.5]
    assert sc.occupancy()[4, 1]
    text = setup.defaults.read_text()
    assert "SIM_WIND_SPD 0\n" in text and "SIM_WIND_T 1\n" in text and "SIM_WIND_DIR 270\n" in text
    assert setup.wind["SIM_WIND_SPD"] == 0.3
    assert setup.serial1 == 5762 + 70 and setup.serial2 == 5763 + 70


@pytest.mark.parametrize("direction", [0.0, 45.0, 90.0, 135.0, 180.0, 270.0, 350.0])
def test_wind_parameters_invert(direction: float):
    p = sitl_wind.wind_params("uniform", 0.5, direction)
    assert p["SIM_WIND_T"] == 1.0 and p["SIM_WIND_TURB"] == 0.0
    flow = sitl_wind.current_from_wind(p["SIM_WIND_SPD"], p["SIM_WIND_DIR"], p["SIM_WIND_DIR_Z"])
    want = (0.5 * math.cos(math.radians(direction)), 0.5 * math.sin(math.radians(direction)), 0.0)
    assert flow == pytest.approx(want, abs=1e-9)


def test_wind_from_north_flows_south_and_3d_elevation():
    # measured on the SITL: SIM_WIND_DIR 0 (from the north) drifts the vehicle south
    assert sitl_wind.current_from_wind(0.5, 0.0) == pytest.approx((-0.5, 0.0, 0.0))
    p = sitl_wind.wind_params("uniform", 0.4, 0.0, elevation_deg=30.0, ndim=3)
    flow = sitl_wind.current_from_wind(p["SIM_WIND_SPD"], p["SIM_WIND_DIR"], p["SIM_WIND_DIR_Z"])
    assert flow == pytest.approx((0.4 * math.cos(math.radians(30)), 0.0, 0.4 * math.sin(math.radians(30))))


def test_other_current_models_are_refused_clearly():
    with pytest.raises(ArdusubError, match="uniform current only"):
        sitl_wind.wind_params("tidal", 0.5, 0.0)


def test_local_ned_is_the_contracts_geodetic_conversion():
    ref = (470000000, 80000000, 0.0)
    n, e, d = frame.local_ned(470000000 + 898, 80000000, -2.0, ref)  # 898e-7 deg of latitude
    assert (n, e, d) == pytest.approx(geodetic_to_ned(47.0000898, 8.0, -2.0, 47.0, 8.0), abs=1e-9)
    assert abs(n - 10.0) < 0.01 and e == 0.0 and d == 2.0
    _, e, _ = frame.local_ned(470000000, 80000000 + 1000, 0.0, ref)
    assert e == pytest.approx(1000 / 898 * n * math.cos(math.radians(47.0)), rel=1e-9)


def test_resolve_binary_says_how_to_build_one(monkeypatch: pytest.MonkeyPatch, tmp_path: Path):
    monkeypatch.delenv(sitl_setup.ARDUSUB_ENV, raising=False)
    with pytest.raises(ArdusubError) as exc:
        sitl_setup.resolve_binary(None)
    msg = str(exc.value)
    assert "--ardusub" in msg and "ARDUSUB_SITL" in msg and "./waf configure --board sitl && ./waf sub" in msg
    assert "\n" not in msg
    with pytest.raises(ArdusubError, match="not an executable"):
        sitl_setup.resolve_binary(tmp_path / "nope")


def test_truth_core_frame_collisions_and_current():
    occ = np.zeros((10, 8), dtype=bool)
    occ[4, 1] = True
    core = TruthCore(grid=ObstacleMap(occ), origin=(-2.0, -1.5), ndim=2, home=(470000000, 80000000, 0.0))
    core.params = {"SIM_WIND_T": 1.0, **sitl_wind.wind_params("uniform", 0.3, 90.0)}
    per_m = 1.0 / frame.local_ned(470000001, 80000000, 0.0, (470000000, 80000000, 0.0))[0]
    assert not core.on_sim_state(470000000, 80000000, -0.1, 1.0, 0.0, 0.0)  # start: cell (2, 1.5)
    t = core.truth(1.0)
    assert t.position == pytest.approx((0.0, 0.0)) and not t.collided
    assert t.current == pytest.approx((0.0, 0.3), abs=1e-9)
    assert t.water_velocity == pytest.approx((1.0, -0.3), abs=1e-9)
    # local (2, 0) is map (4, 1.5) -> cell (4, 2): free; local (2, -0.5) is map (4, 1): obstacle
    assert not core.on_sim_state(470000000 + round(2 * per_m), 80000000, 0.0, 0.0, 0.0, 0.0)
    assert core.on_sim_state(470000000 + round(2 * per_m), 80000000 - round(0.5 * per_m / math.cos(
        math.radians(47))), 0.0, 0.0, 0.0, 0.0)
    assert core.truth(2.0).collided and core.collisions == 1


def test_truth_core_wind_matches_only_when_every_parameter_set_is_read_back():
    # the bridge sets the scenario's current until the SITL's parameters read back equal it; a
    # parameter it sets but never reads back (SIM_WIND_TURB was one) never matched, so the bridge set
    # the scenario's current again every second, over every PARAM_SET of a test or an operator
    wind = sitl_wind.wind_params("uniform", 0.0, 0.0)
    assert set(wind) <= set(WIND_PARAMS)
    core = TruthCore(grid=ObstacleMap(np.zeros((4, 4), dtype=bool)), origin=(0.0, 0.0), ndim=2,
                     home=(470000000, 80000000, 0.0))
    assert not core.wind_matches(wind)  # nothing read back yet
    core.params = {k: wind[k] for k in WIND_PARAMS}  # what the bridge's PARAM_VALUEs hold
    assert core.wind_matches(wind)
    core.params["SIM_WIND_SPD"] = 0.5  # someone else's PARAM_SET
    assert not core.wind_matches(wind)


def test_child_commands_for_ardusub(tmp_path: Path):
    from deploy.launch_children import ArdusubRun, child_commands, child_cwd
    from protocol.scenario import load_scenario

    scen = tmp_path / "s.toml"
    scen.write_text(frame.to_toml(RAW))
    sc = load_scenario(scen)
    setup = sitl_setup.prepare(sc.raw, tmp_path, tmp_path / "sitl", instance=12, name="s")
    run = ArdusubRun(binary=Path("/opt/ardusub"), setup=setup)
    cmds = dict(child_commands(sc, endpoint="tcp/127.0.0.1:7447", vehicle="uuv1", mavlink_port=14555,
                               listen=None, state_dir=tmp_path, ardusub=run))
    assert list(cmds) == ["planner", "estimator", "controller", "ardusub", "sim"]
    sitl = cmds["ardusub"]
    assert sitl[:2] == ["/opt/ardusub", "--wipe"] and "-I" in sitl and sitl[sitl.index("-I") + 1] == "12"
    assert sitl[sitl.index("--serial0") + 1] == "udpclient:127.0.0.1:14555"
    assert str(setup.defaults) in sitl[sitl.index("--defaults") + 1]
    ctl = cmds["controller"]
    assert "udpin:127.0.0.1:14555" in ctl and "--no-compensation" not in ctl
    assert ctl[ctl.index("--velocity-semantics") + 1] == "over_ground"  # ArduSub GUIDED: over ground
    assert cmds["sim"][2] == "sitl.truth" and f"tcp:127.0.0.1:{5762 + 120}" in cmds["sim"]
    assert str(setup.scenario) in cmds["planner"] and str(setup.scenario) in cmds["sim"]
    assert child_cwd("ardusub", run) == setup.work_dir and child_cwd("planner", run) != setup.work_dir
    # the default vehicle is unchanged
    plain = dict(child_commands(sc, endpoint="tcp/127.0.0.1:7447", vehicle="uuv1", mavlink_port=14555,
                                listen=None, state_dir=tmp_path))
    assert list(plain) == ["planner", "estimator", "controller", "sim"] and plain["sim"][2] == "sim"
    ctl = plain["controller"]
    assert ctl[ctl.index("--velocity-semantics") + 1] == "over_ground"  # the scenario's default
    est = plain["estimator"]
    assert est[est.index("--semantics") + 1] == "over_ground"


def test_the_json_physics_path_runs_the_json_model_and_the_projects_physics(tmp_path: Path):
    from deploy.launch_children import ArdusubRun, child_commands
    from protocol.scenario import load_scenario

    raw = {**RAW, "current": {"model": "vortex", "speed": 0.3, "center_x": 5.0, "center_y": 5.0}}
    scen = tmp_path / "s.toml"
    scen.write_text(frame.to_toml(raw))
    sc = load_scenario(scen)
    with pytest.raises(ArdusubError, match="uniform"):  # SITL's own physics: SIM_WIND is uniform
        sitl_setup.prepare(sc.raw, tmp_path, tmp_path / "a", instance=12, name="s")
    setup = sitl_setup.prepare(sc.raw, tmp_path, tmp_path / "sitl", instance=12, name="s", physics="json")
    assert setup.physics == "json" and setup.wind == {}
    assert setup.defaults.read_text() == "SIM_RATE_HZ 400\n"  # no SIM_WIND_*: the JSON backend zeroes it
    run = ArdusubRun(binary=Path("/opt/ardusub"), setup=setup, start=tuple(sc.start))
    cmds = child_commands(sc, endpoint="tcp/127.0.0.1:7447", vehicle="uuv1", mavlink_port=14555,
                          listen=None, state_dir=tmp_path, ardusub=run)
    names = [n for n, _ in cmds]
    assert names == ["planner", "estimator", "controller", "sim", "ardusub"]  # the physics listens first
    c = dict(cmds)
    sitl = c["ardusub"]
    assert sitl[sitl.index("--model") + 1] == "JSON:127.0.0.1"
    sim = c["sim"]
    assert sim[2] == "sim.json_physics" and sim[sim.index("--instance") + 1] == "12"
    assert sim[sim.index("--scenario") + 1] == str(setup.scenario)
    assert sim[sim.index("--current-origin") + 1] == ",".join(f"{x:g}" for x in sc.start)
    with pytest.raises(ArdusubError, match="physics"):
        sitl_setup.prepare(sc.raw, tmp_path, tmp_path / "b", instance=12, physics="gazebo")


def test_no_gps_sets_the_ekf_on_the_dvl_and_feeds_it_from_the_dvl_client(tmp_path: Path):
    from deploy.launch import parse_ekf_origin
    from deploy.launch_children import ArdusubRun, child_commands
    from protocol.scenario import load_scenario

    scen = tmp_path / "s.toml"
    scen.write_text(frame.to_toml(RAW))
    sc = load_scenario(scen)
    setup = sitl_setup.prepare(sc.raw, tmp_path, tmp_path / "sitl", instance=12, name="s", physics="json",
                               no_gps=True)
    lines = setup.defaults.read_text().splitlines()
    assert lines[0] == "SIM_RATE_HZ 400"
    assert lines[1:] == [f"{k} {v:g}" for k, v in sitl_setup.NO_GPS_DEFAULTS.items()]
    assert {"GPS1_TYPE 0", "EK3_SRC1_POSXY 6", "EK3_SRC1_VELXY 6", "VISO_TYPE 1",
            "RNGFND1_TYPE 10"} <= set(lines)
    run = ArdusubRun(binary=Path("/opt/ardusub"), setup=setup, start=tuple(sc.start), dvl_port=16171,
                     ekf_origin=setup.home)
    cmds = child_commands(sc, endpoint="tcp/127.0.0.1:7447", vehicle="uuv1", mavlink_port=14555,
                          listen=None, state_dir=tmp_path, ardusub=run)
    assert [n for n, _ in cmds] == ["planner", "estimator", "controller", "sim", "ardusub", "dvl"]
    c = dict(cmds)
    assert c["sim"][c["sim"].index("--dvl-port") + 1] == "16171"
    dvl = c["dvl"]
    assert dvl[dvl.index("--port") + 1] == "16171"
    assert dvl[dvl.index("--mavlink") + 1] == "tcp:127.0.0.1:5882"  # SERIAL1 of instance 12
    ctl = c["controller"]
    assert ctl[ctl.index("--ekf-origin") + 1] == f"{setup.home[0]:.7f},{setup.home[1]:.7f}"
    assert parse_ekf_origin("47.5,8.25,-3") == (47.5, 8.25, -3.0) and parse_ekf_origin(None) is None
    for bad in ("47", "95,8", "47,8,nan", "a,b"):
        with pytest.raises(ValueError):
            parse_ekf_origin(bad)


def test_the_json_physics_dvl_sees_the_bodys_velocity_heading_and_the_current():
    from sim import rigid_body as rb
    from sim.currents import make_current
    from sim.json_fdm import FdmCore
    from sim.json_physics import dvl_input

    sc = parse_scenario({**RAW, "current": {"model": "uniform", "speed": 0.3, "direction_deg": 90.0}})
    core = FdmCore(body=rb.Body(), current=make_current(sc.current, 2),
                   grid=ObstacleMap(sc.occupancy(), sc.cell_size, sc.origin), ndim=2)
    yaw = math.radians(30.0)
    core.state = rb.RigidState(position=(1.0, 2.0, 0.5), velocity=(0.4, 0.0, 0.0),
                               q=(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)), t=7.0)
    x = dvl_input(core)
    assert x.t == 7.0 and x.yaw == pytest.approx(yaw)
    assert x.position.tolist() == [1.0, 2.0, 0.5] and x.ground_velocity.tolist() == [0.4, 0.0, 0.0]
    assert x.water_velocity.tolist() == [0.4, 0.0, 0.0]  # the current acts once engaged
    core.engage()
    assert dvl_input(core).water_velocity == pytest.approx([0.4, -0.3, 0.0])
