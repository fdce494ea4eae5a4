"""deploy.launch --secrets (deploy.launch_secrets, deploy.launch_children) with a one-vehicle folder
and with a fleet folder (make_secrets --vehicle): which router configuration, accounts and signing
key each child gets; a fleet mission flown by the launcher through the per-vehicle router."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

from bench.support.harness import gone
from deploy import launch_children, launch_secrets
from deploy import make_secrets as ms
from protocol.bus import CREDENTIALS_FILE_ENV
from protocol.scenario import load_scenario
from tests.sitl.test_launch import Launcher, scenario


def commands(tmp: Path, secrets: Path, vehicle: str) -> dict[str, list[str]]:
    sc = load_scenario(scenario(tmp, None))
    return dict(launch_children.child_commands(sc, endpoint="tcp/127.0.0.1:7447", vehicle=vehicle,
                                               mavlink_port=14555, listen="tcp/127.0.0.1:7447", state_dir=tmp,
                                               secrets=secrets))


def arg(cmd: list[str], option: str) -> str:
    return cmd[cmd.index(option) + 1]


def test_one_vehicle_folder(tmp_path: Path) -> None:
    sec = ms.make_secrets(tmp_path / "s")
    cmds = commands(tmp_path, sec.folder, "uuv1")
    assert arg(cmds["router"], "--config") == str(launch_children.SECURE_CONFIG)
    assert arg(cmds["router"], "--usrpwd-dictionary") == str(sec.dictionary)
    key = str(sec.signing_key)
    assert arg(cmds["controller"], "--signing-key") == arg(cmds["sim"], "--signing-key") == key
    env = launch_secrets.child_env("planner", sec.folder, "uuv1")
    assert env[CREDENTIALS_FILE_ENV] == str(sec.credentials("planner"))
    record_env = launch_secrets.child_env("record", sec.folder)
    assert record_env[CREDENTIALS_FILE_ENV] == str(sec.credentials("viewer"))
    # the router gets none (it authenticates others)
    router_env = launch_secrets.child_env("router", sec.folder)
    assert router_env.get(CREDENTIALS_FILE_ENV) == os.environ.get(CREDENTIALS_FILE_ENV)
    launch_secrets.check_secrets(sec.folder, "uuv1")


def test_fleet_folder(tmp_path: Path) -> None:
    sec = ms.make_secrets(tmp_path / "s", vehicles=["uuv1", "uuv2"])
    assert ms.fleet_vehicles(sec.folder) == ("uuv1", "uuv2")
    cmds = commands(tmp_path, sec.folder, "uuv2")
    assert arg(cmds["router"], "--config") == str(launch_children.fleet_router_file(tmp_path))
    key = str(sec.vehicle_signing_key("uuv2"))
    assert arg(cmds["controller"], "--signing-key") == arg(cmds["sim"], "--signing-key") == key
    for name in ("planner", "estimator", "controller", "sim"):
        env = launch_secrets.child_env(name, sec.folder, "uuv2")
        assert env[CREDENTIALS_FILE_ENV] == str(sec.credentials(f"uuv2-{name}"))
    record_env = launch_secrets.child_env("record", sec.folder, "uuv2")
    assert record_env[CREDENTIALS_FILE_ENV] == str(sec.credentials("viewer"))
    launch_secrets.check_secrets(sec.folder, "uuv2")
    with pytest.raises(ValueError, match="holds the accounts of uuv1, uuv2, not of --vehicle uuv3"):
        launch_secrets.check_secrets(sec.folder, "uuv3")
    with pytest.raises(ValueError, match="no credentials"):
        launch_secrets.check_secrets(tmp_path / "empty", "uuv1")


@pytest.mark.sitl
def test_launch_flies_a_fleet_vehicle_through_the_per_vehicle_router(tmp_path: Path) -> None:
    """``make_secrets DIR --vehicle uuv1 --vehicle uuv2`` then ``deploy.launch --secrets DIR
    --vehicle uuv2``: every process of uuv2 runs with uuv2's account through the fleet router
    and the mission completes (each service's subscriptions, queryables, tokens and puts pass
    the per-vehicle rules); a wrong vehicle is refused with one line before anything starts."""
    sec = ms.make_secrets(tmp_path / "s", vehicles=["uuv1", "uuv2"])
    bad = Launcher("--scenario", str(scenario(tmp_path, [8.0, 1.0])), "--secrets", str(sec.folder),
                   "--vehicle", "uuv9", "--log-dir", str(tmp_path / "bad"))
    assert bad.proc.wait(timeout=60) == 2
    assert re.fullmatch(r"launch: --secrets .* not of --vehicle uuv9; .*", bad.text()), bad.text()
    assert not bad.pids()
    la = Launcher("--scenario", str(scenario(tmp_path, [8.0, 1.0])), "--exit-on-arrival", "--timeout", "120",
                  "--secrets", str(sec.folder), "--vehicle", "uuv2", "--log-dir", str(tmp_path / "logs"))
    try:
        rc = la.proc.wait(timeout=150)
    finally:
        la.stop()
    out = la.text()
    assert rc == 0, out
    assert "goal_reached" in out and "collision          no" in out
    assert all(gone(pid) for pid in la.pids().values())
    assert "uuv2-planner" in (tmp_path / "logs" / "zenohd-fleet.json5").read_text()
