"""Console scripts ([project.scripts]) and ``python -m`` entry points: each resolves, takes
``--help`` and exits 0 without starting anything; the installed scripts themselves do too."""

from __future__ import annotations

import importlib
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from protocol.net import free_port

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]


def test_every_process_has_a_console_script():
    assert set(SCRIPTS) == {"uuv", "uuv-planner", "uuv-estimator", "uuv-controller", "uuv-sim", "uuv-router",
                            "uuv-launch", "uuv-dvl", "uuv-current-field"}


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_console_script_help(name, capsys):
    module, func = SCRIPTS[name].split(":")
    fn = getattr(importlib.import_module(module), func)
    with pytest.raises(SystemExit) as exc:
        fn(["--help"])
    assert exc.value.code == 0
    assert "usage" in capsys.readouterr().out


def _installed(name: str) -> str:
    """The console script ``name`` installed beside this interpreter (the venv's bin). Skips when
    the package is not installed as scripts at all; fails when only ``name`` is missing."""
    bindir = str(Path(sys.executable).parent)
    if not any(shutil.which(n, path=bindir) for n in SCRIPTS):
        pytest.skip(f"the package is not installed as scripts beside {sys.executable}")
    path = shutil.which(name, path=bindir)
    assert path is not None, f"{name} is not installed in {bindir} (pip install -e . again?)"
    return path


@pytest.mark.parametrize("name", sorted(SCRIPTS))
def test_installed_script_help(name):
    """What a user types after ``pip install``: the script itself, not ``python -m``."""
    r = subprocess.run([_installed(name), "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.startswith("usage: ") and "show this help message" in r.stdout


def test_installed_uuv_without_a_router_fails_in_one_line():
    port = free_port()
    r = subprocess.run([_installed("uuv"), "status", "--connect", f"tcp/127.0.0.1:{port}",
                        "--timeout", "0.5"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1, r.stderr
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("uuv: no Zenoh router answered at "), r.stderr
    assert r.stdout == ""


@pytest.mark.parametrize("module", ["services.planner", "services.estimator", "services.controller", "sim",
                                    "services.dvl"])
def test_python_m_help(module):
    r = subprocess.run([sys.executable, "-m", module, "--help"], cwd=ROOT, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "usage" in r.stdout


def test_controller_options_are_typed():
    from services.controller.__main__ import parse_args

    cfg, logs = parse_args(["--ekf-origin", "47.5,8.25", "--rate", "1", "--fs-pilot-input", "0"])
    assert cfg.ekf_origin == (47.5, 8.25, 0.0) and cfg.rate == 1.0 and cfg.fs_pilot_input == 0
    assert (cfg.source_system, cfg.source_component) == (1, 191)  # a companion computer, not a GCS
    assert cfg.settings.link_timeout == 3.0 and (logs.level, logs.json) == ("INFO", False)
    for bad in (["--rate", "0.5"], ["--rate", "201"], ["--ekf-origin", "91,0"], ["--ekf-origin", "x"],
                ["--source-system", "0"], ["--link-timeout", "0"]):
        with pytest.raises(SystemExit):
            parse_args(bad)
