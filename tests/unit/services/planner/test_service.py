"""The planner service's command line (services/planner/service.py, parse_args): the planning cost from the
vehicle file or the command line, and numbers it cannot use refused with one line."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.planner.service import parse_args

ROOT = Path(__file__).resolve().parents[4]
SCENARIO = ROOT / "scenarios" / "demo.toml"


def test_the_cost_of_a_goal_without_one_from_the_file_or_the_command_line(tmp_path: Path) -> None:
    assert parse_args(["--scenario", str(SCENARIO)]).settings.cost == "distance"
    cfg = tmp_path / "vehicle.toml"
    cfg.write_text('[planner]\ncost = "time"\n')
    assert parse_args(["--config", str(cfg), "--scenario", str(SCENARIO)]).settings.cost == "time"
    assert parse_args(["--config", str(cfg), "--scenario", str(SCENARIO), "--cost", "energy"]
                      ).settings.cost == "energy"


@pytest.mark.parametrize("argv", [
    ["--cost", "fuel"], ["--speed", "0"], ["--max-speed", "-1"], ["--cell-size", "nan"], ["--deviation", "0"],
    ["--tolerance", "0"], ["--republish", "inf"], ["--max-payload", "10"], ["--clearance", "-0.1"],
])
def test_an_option_it_cannot_use_is_refused_with_one_line(argv: list[str],
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        parse_args(["--scenario", str(SCENARIO), *argv])
    assert exc.value.code == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert last.startswith(f"python -m services.planner: error: argument {argv[0]}"), last


def test_a_cost_in_the_file_it_does_not_know_is_refused(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "vehicle.toml"
    cfg.write_text('[planner]\ncost = "fuel"\n')
    with pytest.raises(SystemExit):
        parse_args(["--config", str(cfg), "--scenario", str(SCENARIO)])
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "[planner] cost" in line and "fuel" in line, line
