"""deploy/systemd/*.service: one unit per process, checked without a running systemd.

Parsed with configparser (strict=False: systemd repeats keys); each ExecStart runs
``python -m <module>`` of this package with options that module's ``--help`` lists; services
restart on failure, are ordered after the router without depending on it, take credentials
from systemd (LoadCredential/EnvironmentFile, never the command line) and are hardened. When
``systemd-analyze`` is installed, ``systemd-analyze verify`` must accept them too.
"""

from __future__ import annotations

import configparser
import importlib.util
import re
import shlex
import shutil
import subprocess
import sys

import pytest

from bench.support.harness import ROOT

UNITS = ROOT / "deploy" / "systemd"
NAMES = ("router", "planner", "estimator", "controller")
MODULES = {"router": "deploy.router", "planner": "services.planner", "estimator": "services.estimator",
           "controller": "services.controller"}
VENV_PYTHON = "/opt/uuv/venv/bin/python"


def unit(name: str) -> configparser.ConfigParser:
    cp = configparser.ConfigParser(strict=False, interpolation=None, empty_lines_in_values=False)
    cp.optionxform = str  # type: ignore[assignment,method-assign]
    cp.read_string((UNITS / f"uuv-{name}.service").read_text())
    return cp


def all_values(name: str, section: str, key: str) -> list[str]:
    """Every value of a repeated key (configparser keeps only the last)."""
    out, cur = [], None
    for line in (UNITS / f"uuv-{name}.service").read_text().splitlines():
        if line.startswith("["):
            cur = line.strip("[]")
        elif cur == section and line.split("=", 1)[0].strip() == key:
            out.append(line.split("=", 1)[1].strip())
    return out


def test_one_unit_per_process():
    assert sorted(p.name for p in UNITS.glob("*.service")) == sorted(f"uuv-{n}.service" for n in NAMES)


@pytest.mark.parametrize("name", NAMES)
def test_unit_structure_restart_and_hardening(name):
    u = unit(name)
    assert {"Unit", "Service", "Install"} <= set(u.sections())
    s = u["Service"]
    assert s["Restart"] == "on-failure"
    assert u["Unit"].get("StartLimitIntervalSec") == "0"  # restarted forever
    assert s["NoNewPrivileges"] == "yes"
    assert s["ProtectSystem"] in ("strict", "full")
    assert s["ProtectHome"] in ("yes", "read-only")
    assert s["PrivateTmp"] == "yes"
    assert s.get("User") and s["User"] != "root"
    assert s["KillSignal"] == "SIGINT"  # the services shut down cleanly on it
    assert u["Install"]["WantedBy"] == "multi-user.target"


@pytest.mark.parametrize("name", [n for n in NAMES if n != "router"])
def test_services_after_router_but_not_bound_to_it(name):
    u = unit(name)["Unit"]
    assert "uuv-router.service" in u["Wants"].split()
    assert "uuv-router.service" in u["After"].split()
    for dep in ("Requires", "Requisite", "BindsTo", "PartOf"):
        assert "uuv-router" not in u.get(dep, ""), f"{dep} would tie {name} to the router"


@pytest.mark.parametrize("name", NAMES)
def test_only_the_control_loop_runs_at_a_real_time_priority(name):
    """The controller's 20 Hz loop is SCHED_FIFO 10 (a planner solve on the same cores cannot delay a
    setpoint: docs/performance.md, "Starved CPU"); its children start normal; every other unit is normal,
    and no unit may change its own policy (RestrictRealtime)."""
    s = unit(name)["Service"]
    assert s["RestrictRealtime"] == "yes"
    if name == "controller":
        assert s["CPUSchedulingPolicy"] == "fifo"
        assert 1 <= int(s["CPUSchedulingPriority"]) <= 49  # below the kernel's own threaded IRQs (50)
        assert s["CPUSchedulingResetOnFork"] == "yes"
    else:
        assert s.get("CPUSchedulingPolicy", "other") in ("other", "batch", "idle")


@pytest.mark.parametrize("name", [n for n in NAMES if n != "router"])
def test_credentials_from_systemd_not_the_command_line(name):
    s = unit(name)["Service"]
    creds = all_values(name, "Service", "LoadCredential")
    assert any(c.startswith("zenoh:/etc/uuv/credentials/") for c in creds)
    assert "UUV_ZENOH_CREDENTIALS=%d/zenoh" in all_values(name, "Service", "Environment")
    assert s["EnvironmentFile"].startswith("-/etc/uuv/")
    cmd = s["ExecStart"]
    assert "--credentials" not in cmd and not re.search(r"passw|secret", cmd, re.I)


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.process
def test_execstart_runs_a_module_with_options_it_knows(name):
    argv = shlex.split(unit(name)["Service"]["ExecStart"])
    assert argv[0] == VENV_PYTHON and argv[1] == "-m"
    module = argv[2]
    assert module == MODULES[name]
    assert importlib.util.find_spec(module) is not None, f"{module} is not importable"
    help_text = subprocess.run([sys.executable, "-m", module, "--help"], cwd=ROOT, capture_output=True,
                               text=True, timeout=60).stdout
    for opt in (a for a in argv[3:] if a.startswith("--")):
        assert opt in help_text, f"{module} has no option {opt}"
    for pre in all_values(name, "Service", "ExecStartPre"):  # "-": its failure does not stop the start
        pre_argv = shlex.split(pre.removeprefix("-"))
        assert pre_argv[:3] == [VENV_PYTHON, "-m", module], pre
        res = subprocess.run([sys.executable, "-m", module, pre_argv[3], "--help"], cwd=ROOT,
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 0, res.stderr
        for opt in (a for a in pre_argv[4:] if a.startswith("--")):
            assert opt in res.stdout, f"{module} {pre_argv[3]} has no option {opt}"
    env = {v.split("=", 1)[0] for v in all_values(name, "Service", "Environment")}
    for var in re.findall(r"\$\{(\w+)\}", " ".join(argv)):
        assert var in env, f"${{{var}}} has no default Environment= in uuv-{name}.service"


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze not installed")
def test_systemd_analyze_verify(tmp_path):
    for p in UNITS.glob("*.service"):  # the venv path exists only on the vehicle
        (tmp_path / p.name).write_text(p.read_text().replace(VENV_PYTHON, sys.executable))
    res = subprocess.run(["systemd-analyze", "verify", *sorted(str(p) for p in tmp_path.glob("*.service"))],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and not res.stderr.strip(), res.stderr
