"""Scenario files refuse a table or key they do not have, in one line naming the file, the table and the
key (as the vehicle configuration file does), instead of ignoring a typo."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from protocol.scenario import CURRENT_PARAMS, TABLES, ScenarioError, load_scenario, parse_scenario
from sim import currents
from sim.service import build_dvl, build_world

ROOT = Path(__file__).resolve().parents[3]
BASE = ('[map]\nsize = [10, 10]\nobstacles = [[5, 5]]\n\n[vehicle]\nstart = [1.0, 1.0]\n\n'
        '[current]\nmodel = "uniform"\nspeed = 0.2\n')


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(text, encoding="utf-8")
    return p


def test_a_typo_under_vehicle_is_refused_in_one_line_naming_file_table_and_key(tmp_path):
    p = write(tmp_path, BASE.replace("[vehicle]\n", "[vehicle]\nsped = 1\n"))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(p)
    assert str(exc.value) == (f"{p.resolve()}: [vehicle] sped: unknown key (known: start, speed, "
                              "max_speed, time_constant, velocity_semantics, hydro, radius)")


@pytest.mark.parametrize("table", list(TABLES))
def test_every_table_refuses_an_unknown_key(tmp_path, table):
    extra = {"controller": "[controller]\n", "sim": "[sim]\n", "goal": "[goal]\nposition = [2.0, 2.0]\n",
             "planner": "[planner]\n"}
    text = BASE + "\n" + extra.get(table, "")
    text = text.replace(f"[{table}]\n", f"[{table}]\nsomething_else = 1\n")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(write(tmp_path, text))
    msg = str(exc.value)
    where = (tmp_path / "s.toml").resolve()
    assert "\n" not in msg and msg.startswith(f"{where}: [{table}] something_else: unknown key")


def test_an_unknown_table_is_refused(tmp_path):
    with pytest.raises(ScenarioError, match=r"s\.toml: \[vehicel\]: unknown table \(known: map, vehicle, "):
        load_scenario(write(tmp_path, BASE + "\n[vehicel]\nspeed = 1.0\n"))


def test_current_keys_depend_on_the_model(tmp_path):
    tidal = BASE.replace('"uniform"', '"tidal"') + "period_s = 60.0\namplitude = 0.4\n"
    assert load_scenario(write(tmp_path, tidal)).current.params == {"period_s": 60.0, "amplitude": 0.4}
    with pytest.raises(ScenarioError, match=r"\[current\] period_s: unknown key of model 'uniform' \(known: "
                                            r"model, speed, direction_deg, elevation_deg\)"):
        load_scenario(write(tmp_path, BASE + "period_s = 60.0\n"))
    # the model's own keys are the simulator's (sim/currents.py)
    assert {m: set(k) for m, k in CURRENT_PARAMS.items()} == {m: set(k) for m, k in currents._KEYS.items()}


def test_every_sim_key_the_simulator_reads_is_known():
    doc = {"map": {"size": [10, 10]}, "vehicle": {"start": [1.0, 1.0]},
           "sim": {"depth": 3.0, "origin": [46.0, 7.0], "water_density": 1025.0, "ekf_delay_s": 1.0,
                   "seed": 3, "dvl_rate_hz": 5.0, "dvl_noise": 0.02, "dvl_lock_loss": [[1.0, 2.0]],
                   "dvl_port": 0, "dvl_ping_hz": 8.0, "dvl_water_tracking": True, "seafloor_depth": 12.0,
                   "dvl_link_cut": [[3.0, 4.0]]}}
    assert set(doc["sim"]) == set(TABLES["sim"])
    sc = parse_scenario(doc)
    world, opts = build_world(sc)
    assert opts == {"origin": (46.0, 7.0), "density": 1025.0, "ekf_delay": 1.0}
    dvl = build_dvl(sc, world, None)
    assert dvl is not None and dvl.water_tracking and dvl.cfg.ping_hz == 8.0 and dvl.seabed.floor == 12.0
    assert dvl.cfg.water_noise == 0.02 and dvl.cfg.lock_loss == ((1.0, 2.0),)
    assert dvl.cfg.link_cut == ((3.0, 4.0),)


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("*.toml")), ids=lambda p: p.name)
def test_every_shipped_scenario_loads(path):
    sc = load_scenario(path)
    assert sc.occupancy().ndim == sc.ndim and sc.goal is not None


def test_the_launcher_stops_on_a_typo_with_that_line(tmp_path):
    p = write(tmp_path, BASE.replace("[vehicle]\n", "[vehicle]\nsped = 1\n"))
    r = subprocess.run([sys.executable, "-m", "deploy.launch", "--scenario", str(p), "--port", "0"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines() == [
        f"launch: {p.resolve()}: [vehicle] sped: unknown key "
        "(known: start, speed, max_speed, time_constant, velocity_semantics, hydro, radius)"]


def test_the_vehicle_size_keys_and_their_refusals(tmp_path):
    sc = load_scenario(write(tmp_path, BASE.replace("[vehicle]\n", "[vehicle]\nradius = 0.29\n")
                             + "\n[planner]\nclearance = 0.1\n"))
    assert (sc.radius, sc.clearance) == (0.29, 0.1)
    plain = load_scenario(write(tmp_path, BASE))
    assert (plain.radius, plain.clearance) == (0.0, 0.0)
    for text, what in ((BASE.replace("[vehicle]\n", "[vehicle]\nradius = -0.5\n"),
                        "[vehicle] radius must lie"),
                       (BASE + "\n[planner]\nclearance = true\n", "[planner] clearance must be a finite"),
                       (BASE + "\n[planner]\nclearence = 0.1\n", "[planner] clearence: unknown key")):
        with pytest.raises(ScenarioError) as exc:
            load_scenario(write(tmp_path, text))
        assert what in str(exc.value) and "\n" not in str(exc.value)
    # the simulator takes the hull from the scenario, and refuses a start where it overlaps an obstacle
    world, _ = build_world(sc)
    assert world.grid.radius == 0.29
    near = parse_scenario({"map": {"size": [10, 10], "obstacles": [[5, 5]]},
                           "vehicle": {"start": [4.3, 5.0], "radius": 0.29}})
    with pytest.raises(ScenarioError, match="its hull of radius 0.29 m overlaps one"):
        build_world(near)
    assert build_world(near, radius=0.0)[0].grid.radius == 0.0
