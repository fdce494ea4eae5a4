"""protocol.bus's argument parsing (no session): every service's shared options, parsed over the
vehicle file, with ``--vehicle`` checked in one line."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from protocol.bus import DEFAULT_CONNECT, parse_service

SCENARIO = Path(__file__).resolve().parents[3] / "scenarios" / "demo.toml"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="svc")
    p.add_argument("--rate", type=float, default=5.0)
    return p


def test_parse_service_gives_the_bus_the_vehicle_and_the_logging():
    a = parse_service(parser(), "estimator", ["--rate", "2", "--vehicle", "auv7", "-e", "tcp/127.0.0.1:7500",
                                              "--log-level", "DEBUG"])
    assert a.ns.rate == 2.0 and a.vehicle == "auv7"
    assert a.bus.connect == ("tcp/127.0.0.1:7500",) and a.bus.mode == "client"
    assert a.log.level == "DEBUG" and a.log.json is False
    assert parse_service(parser(), "estimator", []).bus.connect == (DEFAULT_CONNECT,)


def test_parse_service_reads_the_vehicle_file_under_the_command_line(tmp_path: Path):
    f = tmp_path / "vehicle.toml"
    f.write_text('[vehicle]\nid = "auv3"\n')
    assert parse_service(parser(), "estimator", ["--config", str(f)]).vehicle == "auv3"
    assert parse_service(parser(), "estimator", ["--config", str(f), "--vehicle", "auv4"]).vehicle == "auv4"


@pytest.mark.parametrize("bad", ["a/b", "", "x*"])
def test_a_bad_vehicle_is_refused_in_one_line(bad: str, capsys: pytest.CaptureFixture[str]):
    with pytest.raises(SystemExit) as exc:
        parse_service(parser(), "estimator", ["--vehicle", bad])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("svc: error: ") and "vehicle" in err[-1]


@pytest.mark.parametrize("module", ["services.dvl.__main__", "services.estimator.__main__",
                                    "services.controller.__main__", "sim.__main__"])
def test_every_service_refuses_a_bad_vehicle(module: str, capsys: pytest.CaptureFixture[str]):
    import importlib

    parse_args = importlib.import_module(module).parse_args
    argv = ["--scenario", str(SCENARIO)] if module == "sim.__main__" else []
    with pytest.raises(SystemExit) as exc:
        parse_args([*argv, "--vehicle", "a/b"])
    assert exc.value.code == 2 and "error: " in capsys.readouterr().err
    cfg, _ = parse_args([*argv, "--vehicle", "auv9"])
    assert cfg.vehicle == "auv9"
