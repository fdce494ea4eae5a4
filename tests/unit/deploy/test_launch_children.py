"""deploy.launch_children: the launcher's command tables (the ArduSub SITL ones are tested with its
set-up in tests/unit/sitl/test_setup.py, the --secrets ones in tests/security/test_launch_secrets.py)."""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from deploy.launch_children import (
    ROOT,
    SERVICES,
    child_commands,
    child_cwd,
    record_command,
    scenario_dvl_port,
    tlog_beside,
    velocity_semantics,
)
from protocol.scenario import load_scenario

SCENARIO = ROOT / "scenarios" / "demo.toml"


def test_velocity_semantics_from_the_scenario_or_ardusub():
    assert velocity_semantics(SimpleNamespace(), None) == "over_ground"  # a scenario without the key
    assert velocity_semantics(SimpleNamespace(velocity_semantics="water_relative"), None) == "water_relative"
    assert velocity_semantics(SimpleNamespace(velocity_semantics="over_ground"), None) == "over_ground"
    assert velocity_semantics(SimpleNamespace(velocity_semantics="water_relative"), object()) == "over_ground"


def test_the_stack_router_first_then_the_services_then_the_simulator(tmp_path: Path):
    cmds = child_commands(load_scenario(SCENARIO), endpoint="tcp/127.0.0.1:7447", vehicle="uuv1",
                          mavlink_port=14555, listen="tcp/127.0.0.1:7447", state_dir=tmp_path)
    assert [n for n, _ in cmds] == ["router", *SERVICES]
    c = dict(cmds)
    assert c["router"] == [sys.executable, "-m", "deploy.router", "--listen", "tcp/127.0.0.1:7447"]
    assert c["planner"][c["planner"].index("--state-file") + 1] == str(tmp_path / "planner-state.json")
    assert "udpin:127.0.0.1:14555" in c["controller"] and "udpout:127.0.0.1:14555" in c["sim"]
    for name in SERVICES:
        assert c[name][-4:] == ["--vehicle", "uuv1", "--connect", "tcp/127.0.0.1:7447"]
    connected = child_commands(load_scenario(SCENARIO), endpoint="tcp/10.0.0.1:7447", vehicle="uuv1",
                               mavlink_port=1, listen=None, state_dir=tmp_path)
    assert [n for n, _ in connected] == list(SERVICES)  # --connect: no router of its own


@pytest.mark.parametrize(("dvl_port", "expected"), [(16171, 16171), (65535, 65535), (0, None), (70000, None),
                                                    (True, None), ("16171", None), (None, None)])
def test_only_a_real_port_of_the_scenario_starts_the_dvl_client(dvl_port: object, expected: int | None):
    sc = SimpleNamespace(raw={"sim": {} if dvl_port is None else {"dvl_port": dvl_port}})
    assert scenario_dvl_port(sc) == expected  # type: ignore[arg-type]
    assert scenario_dvl_port(SimpleNamespace(raw={})) is None  # type: ignore[arg-type]


def test_the_recorder_watches_the_stack_with_the_scenario_it_flies(tmp_path: Path):
    cfg = tmp_path / "vehicle.toml"
    name, cmd = record_command(Path("rec.mcap"), endpoint="tcp/127.0.0.1:7447", vehicle="uuv2",
                               scenario=SCENARIO, vehicle_config=cfg)
    assert name == "record"
    assert cmd == [sys.executable, "-m", "deploy.cli", "record", str(Path("rec.mcap").resolve()),
                   "--config", str(cfg), "--connect", "tcp/127.0.0.1:7447", "--vehicle", "uuv2",
                   "--timeout", "60", "--scenario", str(SCENARIO)]
    assert "--config" not in record_command(Path("r.mcap"), endpoint="e", vehicle="v", scenario=SCENARIO)[1]


def test_the_tlog_beside_the_recording_and_the_children_in_the_repository():
    assert tlog_beside(None) is None
    assert tlog_beside(Path("out/m.mcap")) == Path("out/m.tlog").resolve()
    assert child_cwd("planner", None) == child_cwd("ardusub", None) == ROOT
