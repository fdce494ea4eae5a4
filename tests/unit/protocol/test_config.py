"""The vehicle configuration file (protocol/config.py, deploy/vehicle.toml) and logging
(protocol/logs.py): unknown and bad keys name the key and the file, precedence is built-in
default < file < command line on the real service parsers, the shipped file equals the built-in
defaults, and log lines are one per event (text or JSON)."""

from __future__ import annotations

import dataclasses
import json
import logging
import re
from pathlib import Path

import pytest

from protocol import config
from protocol.bus import DEFAULT_CONNECT
from protocol.config import ConfigError
from protocol.logs import LogOptions, configure_logging

ROOT = Path(__file__).resolve().parents[3]
SHIPPED = ROOT / "deploy" / "vehicle.toml"
SCENARIO = ROOT / "scenarios" / "demo.toml"


def write(tmp_path: Path, text: str, name: str = "vehicle.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


# --------------------------------------------------------------------------- the loader
def test_unknown_key_names_the_key_the_section_and_the_file(tmp_path):
    p = write(tmp_path, "[controller]\nmax_sped = 1.0\n")
    with pytest.raises(ConfigError) as exc:
        config.load(p)
    msg = str(exc.value)
    assert msg.startswith(f"{p}: [controller] max_sped: unknown key (known: ")
    assert "max_speed" in msg and "\n" not in msg


def test_unknown_section_names_it_and_the_file(tmp_path):
    p = write(tmp_path, "[controler]\nmax_speed = 1.0\n")
    with pytest.raises(ConfigError, match=re.escape(f"{p}: [controler]: unknown section (known: vehicle")):
        config.load(p)


@pytest.mark.parametrize(("text", "key", "what"), [
    ('[controller]\nmax_speed = "fast"\n', "[controller] max_speed", "expected a finite number"),
    ("[controller]\ncompensation = 1\n", "[controller] compensation", "expected true or false"),
    ("[sim]\nsystem_id = 1.5\n", "[sim] system_id", "expected an integer"),
    ("[sim]\nsystem_id = 300\n", "[sim] system_id", "must be <= 255"),
    ("[planner]\ndeviation = 0\n", "[planner] deviation", "must be > 0 m"),
    ('[zenoh]\nconnect = "tcp/127.0.0.1:7447"\n', "[zenoh] connect", "expected a list of strings"),
    ('[zenoh]\nmode = "router"\n', "[zenoh] mode", "must be one of client, peer"),
    ("[controller]\nekf_origin = [47.5]\n", "[controller] ekf_origin", "expected 2 or 3 numbers"),
    ("[vehicle]\nid = 7\n", "[vehicle] id", "expected a non-empty string"),
    ('[vehicle]\nid = "uuv/1"\n', "[vehicle] id", "is not one key segment"),
    ("[logging]\nlevel = \"loud\"\n", "[logging] level", "must be one of DEBUG"),
    ("[vehicle]\nradius = -0.1\n", "[vehicle] radius", "must be >= 0 m"),
    ('[planner]\nclearance = "wide"\n', "[planner] clearance", "expected a finite number"),
    ("controller = 3\n", "controller", "must be a table"),
])
def test_bad_value_names_the_key_and_the_file(tmp_path, text, key, what):
    p = write(tmp_path, text)
    with pytest.raises(ConfigError) as exc:
        config.load(p)
    assert str(exc.value).startswith(f"{p}: {key}: ") and what in str(exc.value)


def test_not_toml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="not valid TOML"):
        config.load(write(tmp_path, "[controller\n"))
    with pytest.raises(ConfigError, match="cannot read the configuration file.*give --config an existing"):
        config.load(tmp_path / "absent.toml")


def test_every_key_maps_onto_an_option_of_each_of_its_processes():
    parsers = {"controller": _parser_of("controller"), "estimator": _parser_of("estimator"),
               "sim": _parser_of("sim"), "planner": _parser_of("planner"), "cli": _cli_parser(),
               "launch": _parser_of("launch"), "dvl": _parser_of("dvl")}
    for key in config.KEYS:
        assert key.kind in config.KINDS, key.label
        for process, dest in key.targets.items():
            dests = {a.dest for _, a in config._actions(parsers[process])}
            assert dest in dests, f"{key.label}: {process} has no option with dest {dest!r}"


# --------------------------------------------------------------------------- precedence
def test_precedence_default_file_command_line_on_the_controller(tmp_path):
    from services.controller.__main__ import parse_args

    p = write(tmp_path, '[vehicle]\nid = "auv7"\n[zenoh]\nconnect = ["tcp/127.0.0.1:7500"]\n'
                        'credentials = "ctl.cred"\n[controller]\nmax_speed = 1.5\ncompensation = false\n'
                        "ekf_origin = [47.5, 8.25]\n[logging]\nlevel = \"debug\"\njson = true\n")
    default, logs = parse_args([])
    assert default.settings.max_speed == 2.0 and default.vehicle == "uuv1"
    assert default.bus.connect == (DEFAULT_CONNECT,) and logs == LogOptions("INFO", False)
    filed, logs = parse_args(["--config", str(p)])
    assert filed.settings.max_speed == 1.5 and filed.vehicle == "auv7" and not filed.settings.compensation
    assert filed.bus.connect == ("tcp/127.0.0.1:7500",) and filed.ekf_origin == (47.5, 8.25, 0.0)
    assert filed.bus.credentials_file == tmp_path / "ctl.cred"  # relative to the file's folder
    assert logs == LogOptions("DEBUG", True)
    cli, logs = parse_args(["--config", str(p), "--max-speed", "1.2", "--vehicle", "auv8",
                            "--connect", "tcp/127.0.0.1:7600", "--log-level", "warning"])
    assert cli.settings.max_speed == 1.2 and cli.vehicle == "auv8"
    assert cli.bus.connect == ("tcp/127.0.0.1:7600",)  # replaces the file's endpoints, not added to them
    assert logs == LogOptions("WARNING", True)
    # what the file does not set keeps its built-in default
    assert cli.settings.tolerance == default.settings.tolerance and cli.rate == default.rate


def test_the_file_is_checked_by_the_options_own_type(tmp_path, capsys):
    from services.controller.__main__ import parse_args

    p = write(tmp_path, "[controller]\nmax_speed = 50\n")
    with pytest.raises(SystemExit) as exc:
        parse_args(["--config", str(p)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"python -m services.controller: {p}: [controller] max_speed: "
                   "must lie in (0, 20] m/s, got '50.0'")
    with pytest.raises(SystemExit):
        parse_args(["--config", str(write(tmp_path, '[vehicle]\nvelocity_semantics = "sideways"\n'))])
    assert "[vehicle] velocity_semantics: must be one of" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse_args(["--config", str(write(tmp_path, '[controller]\nvelocity_semantics = "over_ground"\n'))])
    assert "[controller] velocity_semantics: moved to [vehicle] velocity_semantics" in capsys.readouterr().err


def test_controller_setpoint_from_the_file_and_its_refusals(tmp_path, capsys):
    from services.controller.__main__ import parse_args

    cfg, _ = parse_args(["--config", str(write(tmp_path, '[controller]\nsetpoint = "position_velocity"\n'))])
    assert cfg.settings.setpoint == "position_velocity" and cfg.settings.setpoint_kind == "position_velocity"
    assert parse_args([])[0].settings.setpoint_kind == "velocity"  # by the semantics: over_ground
    with pytest.raises(SystemExit):
        parse_args(["--config", str(write(tmp_path, '[controller]\nsetpoint = "position"\n'))])
    assert "[controller] setpoint: must be one of" in capsys.readouterr().err
    for bad, words in ((["--frame", "body_frd"], "sends its targets in local_ned"),
                       (["--velocity-semantics", "water_relative"], "needs an over_ground vehicle")):
        with pytest.raises(SystemExit) as exc:
            parse_args(["--setpoint", "position_velocity", *bad])
        assert exc.value.code == 2 and words in capsys.readouterr().err


def test_planner_estimator_and_sim_read_their_sections(tmp_path):
    from services.controller.__main__ import parse_args as controller
    from services.estimator.__main__ import parse_args as estimator
    from services.planner.service import parse_args as planner
    from sim.__main__ import parse_args as sim

    p = write(tmp_path, '[vehicle]\nid = "auv7"\nvelocity_semantics = "water_relative"\n'
                        '[planner]\ndeviation = 2.5\nsmooth = true\n'
                        'state_file = "state/goal.json"\n[estimator]\nrate = 2.0\n'
                        '[sim]\nrate = 100.0\n[mavlink]\nsigning_key = "k.key"\n')
    pl = planner(["--config", str(p), "--scenario", str(SCENARIO)])
    assert (pl.vehicle, pl.settings.deviation, pl.settings.smooth) == ("auv7", 2.5, True)
    assert pl.state_file == tmp_path / "state" / "goal.json"
    assert planner(["--config", str(p), "--deviation", "3"]).settings.deviation == 3.0
    es, _ = estimator(["--config", str(p)])
    assert (es.vehicle, es.rate, es.semantics) == ("auv7", 2.0, "water_relative")
    ct, _ = controller(["--config", str(write(tmp_path, '[vehicle]\nvelocity_semantics = "water_relative"\n',
                                              "c.toml"))])  # the one key sets both
    assert ct.settings.semantics == "water_relative"
    si, _ = sim(["--config", str(p), "--scenario", str(SCENARIO)])
    assert (si.vehicle, si.rate, si.signing_key) == ("auv7", 100.0, tmp_path / "k.key")


def test_the_cli_reads_vehicle_connect_and_credentials(tmp_path):
    p = write(tmp_path, '[vehicle]\nid = "auv7"\n[zenoh]\nconnect = ["tcp/127.0.0.1:7500"]\n'
                        'credentials = "op.cred"\n[controller]\nmax_speed = 1.0\n')
    for argv in (["status"], ["goal", "1", "2"], ["watch"], ["record", "x.mcap"]):
        ns = config.parse(_cli_parser(), "cli", [*argv, "--config", str(p)])
        assert (ns.vehicle, ns.connect, Path(ns.credentials)) == ("auv7", ["tcp/127.0.0.1:7500"],
                                                                  tmp_path / "op.cred")
    ns = config.parse(_cli_parser(), "cli", ["status", "--config", str(p), "--vehicle", "auv9"])
    assert ns.vehicle == "auv9" and ns.log_level == "WARNING"


def test_the_launcher_passes_the_file_to_every_service(tmp_path):
    from deploy.launch_children import child_commands
    from protocol.scenario import load_scenario

    cfg = tmp_path / "vehicle.toml"
    cmds = dict(child_commands(load_scenario(SCENARIO), endpoint="tcp/127.0.0.1:7447", vehicle="uuv1",
                               mavlink_port=14555, listen="tcp/127.0.0.1:7447", state_dir=tmp_path,
                               vehicle_config=cfg))
    assert "--config" not in cmds["router"]  # the router's --config is its zenoh json5 file
    for name in ("planner", "estimator", "controller", "sim"):
        cmd = cmds[name]
        assert cmd[cmd.index("--config") + 1] == str(cfg)
        assert cmd.index("--config") < cmd.index("--vehicle")  # the launcher's own options win


    assert "dvl" not in cmds  # the demo has no simulated DVL


def test_the_launcher_starts_the_dvl_client_on_the_simulated_dvl(tmp_path):
    from deploy.launch_children import child_commands
    from protocol.scenario import load_scenario

    sc = tmp_path / "dvl.toml"
    sc.write_text(SCENARIO.read_text().replace("[sim]\n", "[sim]\ndvl_port = 16999\n").replace(
        '"../maps/demo.npy"', f'"{(ROOT / "maps" / "demo.npy").as_posix()}"'))
    cmds = dict(child_commands(load_scenario(sc), endpoint="tcp/127.0.0.1:7447", vehicle="uuv3",
                               mavlink_port=14555, listen=None, state_dir=tmp_path))
    dvl = cmds["dvl"]
    assert dvl[dvl.index("--host") + 1] == "127.0.0.1" and dvl[dvl.index("--port") + 1] == "16999"
    assert dvl[dvl.index("--vehicle") + 1] == "uuv3" and "services.dvl" in dvl


def test_the_sim_takes_ground_station_links_from_the_file_or_the_command_line(tmp_path):
    from deploy.launch_children import child_commands
    from protocol.scenario import load_scenario
    from sim.__main__ import parse_args as sim

    p = write(tmp_path, '[sim]\ngcs = ["udpin:127.0.0.1:14551", "tcpin:127.0.0.1:5763"]\n')
    scen = ["--scenario", str(SCENARIO)]
    assert sim(scen)[0].gcs == ()
    assert sim([*scen, "--config", str(p)])[0].gcs == ("udpin:127.0.0.1:14551", "tcpin:127.0.0.1:5763")
    assert sim([*scen, "--config", str(p), "--gcs", "udpin:127.0.0.1:9"])[0].gcs == ("udpin:127.0.0.1:9",)
    cmds = dict(child_commands(load_scenario(SCENARIO), endpoint="tcp/127.0.0.1:7447", vehicle="uuv1",
                               mavlink_port=14555, listen=None, state_dir=tmp_path,
                               gcs=("udpin:127.0.0.1:14551", "tcpin:127.0.0.1:5763")))
    cmd = cmds["sim"]
    assert [cmd[i + 1] for i, a in enumerate(cmd) if a == "--gcs"] == ["udpin:127.0.0.1:14551",
                                                                       "tcpin:127.0.0.1:5763"]
    assert "--gcs" not in cmds["controller"]


# --------------------------------------------------------------------------- the shipped file
def test_shipped_file_loads_and_documents_every_key():
    vc = config.load(SHIPPED)
    text = SHIPPED.read_text()
    sections = re.split(r"^\[(\w+)\]\s*$", text, flags=re.M)
    body = dict(zip(sections[1::2], sections[2::2], strict=True))
    assert set(body) == set(config.SECTIONS)
    for key in config.KEYS:  # set, or shown commented out, in its own section
        written = (key.section, key.name) in vc.values
        shown = re.search(rf"^# {key.name} = ", body[key.section], flags=re.M)
        assert written or shown, f"{key.label} is not documented in {SHIPPED.name}"


def test_shipped_file_equals_the_built_in_defaults():
    from services.controller.__main__ import parse_args as controller
    from services.estimator.__main__ import parse_args as estimator
    from services.planner.service import parse_args as planner
    from sim.__main__ import parse_args as sim

    with_file = ["--config", str(SHIPPED)]
    assert controller(with_file) == controller([])
    assert estimator(with_file) == estimator([])
    scen = ["--scenario", str(SCENARIO)]
    assert sim([*scen, *with_file]) == sim(scen)
    a, b = planner([*scen, *with_file]), planner(scen)
    for f in dataclasses.fields(a):
        if f.name != "occupancy":
            assert getattr(a, f.name) == getattr(b, f.name), f.name
    ns = config.parse(_cli_parser(), "cli", ["status", *with_file])
    assert (ns.vehicle, tuple(ns.connect), ns.credentials) == ("uuv1", (DEFAULT_CONNECT,), None)


# --------------------------------------------------------------------------- logging
@pytest.fixture
def captured_stderr(capsys):
    root = logging.getLogger()
    level = root.level
    yield capsys
    for h in list(root.handlers):
        if getattr(h, "_uuv_handler", False):
            root.removeHandler(h)
    root.setLevel(level)


def test_json_lines_carry_time_level_service_vehicle_logger_message(captured_stderr):
    configure_logging("estimator", "INFO", json=True, vehicle="auv7")
    log = logging.getLogger("services.estimator")
    log.info("estimate %d\nsecond line", 3)
    log.debug("not shown at INFO")
    try:
        raise RuntimeError("boom")
    except RuntimeError:
        log.exception("failed")
    lines = captured_stderr.readouterr().err.splitlines()
    assert len(lines) == 2
    first, second = (json.loads(ln) for ln in lines)
    assert {k: first[k] for k in ("level", "service", "vehicle", "logger", "message")} == {
        "level": "INFO", "service": "estimator", "vehicle": "auv7", "logger": "services.estimator",
        "message": "estimate 3\nsecond line"}
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z", first["time"])
    assert second["level"] == "ERROR" and "RuntimeError: boom" in second["exc"]


def test_text_lines_are_one_per_event(captured_stderr):
    configure_logging("planner", "DEBUG")
    configure_logging("planner", "DEBUG")  # again: still one handler, one line per event
    log = logging.getLogger("services.planner")
    try:
        raise RuntimeError("boom")
    except RuntimeError:
        log.exception("failed")
    lines = captured_stderr.readouterr().err.splitlines()
    assert len(lines) == 1
    assert " planner ERROR services.planner: failed | Traceback" in lines[0]
    assert "RuntimeError: boom" in lines[0]


# --------------------------------------------------------------------------- the parsers of the processes
def _parser_of(process: str):
    """The argparse parser a process builds (captured from config.parse)."""
    seen = {}
    real = config.parse

    def capture(parser, proc, argv):
        seen[proc] = parser
        raise _Captured

    config.parse = capture
    try:
        try:
            if process == "controller":
                from services.controller.__main__ import parse_args
                parse_args([])
            elif process == "estimator":
                from services.estimator.__main__ import parse_args as pe
                pe([])
            elif process == "sim":
                from sim.__main__ import parse_args as ps
                ps([])
            elif process == "planner":
                from services.planner.service import parse_args as pp
                pp([])
            elif process == "launch":
                from deploy.launch import main
                main([])
            elif process == "dvl":
                from services.dvl.__main__ import parse_args as pd
                pd([])
        except _Captured:
            pass
    finally:
        config.parse = real
    return seen[process]


class _Captured(Exception):
    pass


def _cli_parser():
    from deploy.cli import parser

    return parser()


def test_the_launcher_refuses_a_bad_file_in_one_line(tmp_path, capsys):
    from deploy.launch import main

    bad = write(tmp_path, "[controller]\nmax_sped = 1.0\n")
    with pytest.raises(SystemExit) as exc:
        main(["--config", str(bad)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"python -m deploy.launch: {bad}: [controller] max_sped: unknown key (known: "
                   + ", ".join(config.SECTIONS["controller"]) + ")")
    creds = write(tmp_path, '[zenoh]\ncredentials = "planner.cred"\n', "creds.toml")
    assert main(["--config", str(creds), "--secrets", str(tmp_path)]) == 2
    assert "[zenoh] credentials: --secrets gives every process its own credentials" in capsys.readouterr().err


def test_every_option_of_a_service_is_a_key_or_not_vehicle_config():
    """A new option of a service either gets a key in the file or is listed here as belonging to the
    scenario or the map (not the vehicle)."""
    not_vehicle = {"config", "help", "scenario", "map", "cell_size", "map_origin", "map_origin_geo"}
    for process in (*config.SERVICES, *config.PERIPHERALS):
        mapped = {k.targets[process] for k in config.KEYS if process in k.targets}
        dests = {a.dest for _, a in config._actions(_parser_of(process))}
        assert dests - mapped - not_vehicle == set(), f"{process}: options without a key in the vehicle file"


def test_one_arrival_radius_for_the_planner_and_the_controller(tmp_path, capsys):
    from services.controller.__main__ import parse_args as controller
    from services.planner.service import parse_args as planner

    p = write(tmp_path, "[vehicle]\narrival_tolerance = 0.4\n")
    ct, _ = controller(["--config", str(p)])
    pl = planner(["--config", str(p), "--scenario", str(SCENARIO)])
    assert ct.settings.tolerance == pl.settings.tolerance == 0.4
    for section in ("planner", "controller"):
        with pytest.raises(SystemExit):
            controller(["--config", str(write(tmp_path, f"[{section}]\ntolerance = 0.3\n", "old.toml"))])
        assert f"[{section}] tolerance: moved to [vehicle] arrival_tolerance" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        controller(["--config", str(write(tmp_path, "[vehicle]\narrival_tolerance = 0\n", "zero.toml"))])
    assert "[vehicle] arrival_tolerance" in capsys.readouterr().err


def test_the_vehicle_size_from_the_file_the_scenario_or_the_command_line(tmp_path, capsys):
    """[vehicle] radius reaches the planner and the simulator, [planner] clearance the planner; the
    command line wins over the file, the file over the scenario's [vehicle] radius / [planner] clearance."""
    from services.planner.service import parse_args as planner
    from sim.__main__ import parse_args as sim

    text = SCENARIO.read_text().replace('"../maps/demo.npy"', f'"{ROOT / "maps" / "demo.npy"}"')
    scen = write(tmp_path, text.replace("[vehicle]\n", "[vehicle]\nradius = 0.2\n")
                 + "\n[planner]\nclearance = 0.05\n", "scenario.toml")
    s = planner(["--scenario", str(scen)]).settings
    assert (s.radius, s.clearance) == (0.2, 0.05)
    p = write(tmp_path, "[vehicle]\nradius = 0.29\n[planner]\nclearance = 0.1\n")
    s = planner(["--config", str(p), "--scenario", str(scen)]).settings
    assert (s.radius, s.clearance) == (0.29, 0.1)
    s = planner(["--config", str(p), "--scenario", str(scen), "--radius", "0.3", "--clearance", "0"]).settings
    assert (s.radius, s.clearance) == (0.3, 0.0)
    assert planner(["--scenario", str(SCENARIO)]).settings.radius == 0.0  # the demo: a point vehicle
    si, _ = sim(["--config", str(p), "--scenario", str(SCENARIO)])
    assert si.radius == 0.29
    assert sim(["--scenario", str(SCENARIO)])[0].radius is None  # the scenario's then
    typo = write(tmp_path, "[planner]\nclearence = 0.1\n", "typo.toml")
    with pytest.raises(SystemExit):
        planner(["--config", str(typo)])
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"python -m services.planner: {typo}: [planner] clearence: unknown key (known: "
                   + ", ".join(config.SECTIONS["planner"]) + ")"]
    with pytest.raises(SystemExit):
        planner(["--scenario", str(SCENARIO), "--radius", "-1"])
    assert "argument --radius: must be a finite number >= 0" in capsys.readouterr().err
