"""deploy.current_field's field building (no bus): a scenario's model on its map's cells or on coarser nodes
that still cover it, a file on its own nodes, and one-line refusals of what it cannot place."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from deploy.cli_text import CliError
from deploy.current_field import build, main, parser
from services.planner.costs import field_on_grid

ROOT = Path(__file__).resolve().parents[3]


def ns(*argv: str):
    return parser().parse_args(["--id", "t", *argv])


def test_a_scenario_model_on_its_map_and_on_coarser_nodes_covering_it():
    demo = str(ROOT / "scenarios" / "demo.toml")  # 30 x 30 cells of 1 m, uniform 0.5 m/s towards 135 deg
    f = build(ns("--model", demo), 0.0)
    assert f.shape == (30, 30) and f.spacing == (1.0, 1.0) and f.origin == (0.0, 0.0) and f.source == "model"
    c = 0.5 * np.array([math.cos(math.radians(135.0)), math.sin(math.radians(135.0))])
    assert np.allclose(f.values(), c, atol=1e-6)
    g = build(ns("--model", demo, "--spacing", "4", "--valid-for", "60", "--source", "forecast"), 0.0)
    assert g.shape == (9, 9) and g.spacing == (4.0, 4.0) and g.source == "forecast"
    assert g.valid_until == pytest.approx(g.stamp + 60.0)
    assert build(ns("--model", demo, "--spacing", "10"), 5.0, 3).id == "t.3"  # --advance's k-th put
    on_map = field_on_grid(g.values(), g.origin, g.spacing, (30, 30), (0.0, 0.0), 1.0)  # covers the map
    assert np.allclose(on_map, c, atol=1e-6)


def test_a_file_on_its_own_nodes_and_refusals(tmp_path: Path):
    north, east = np.arange(0.0, 50.0, 10.0), np.arange(-5.0, 20.0, 5.0)
    u = np.fromfunction(lambda i, j: 0.01 * j, (len(north), len(east)))
    np.savez(tmp_path / "f.npz", north=north, east=east, u=u, v=-u)
    f = build(ns("--file", str(tmp_path / "f.npz")), 0.0)
    assert f.shape == (5, 5) and f.origin == (0.0, -5.0) and f.spacing == (10.0, 5.0)
    assert np.allclose(f.values()[..., 1], u) and np.allclose(f.values()[..., 0], -u)  # north v, east u
    np.savez(tmp_path / "uneven.npz", north=np.array([0.0, 1.0, 5.0]), east=east, u=np.zeros((3, 5)),
             v=np.zeros((3, 5)))
    with pytest.raises(CliError, match="not evenly spaced; give --spacing"):
        build(ns("--file", str(tmp_path / "uneven.npz")), 0.0)
    np.savez(tmp_path / "geo.npz", lat=np.array([47.0, 47.1]), lon=np.array([8.0, 8.1]), u=np.zeros((2, 2)),
             v=np.zeros((2, 2)))
    with pytest.raises(CliError, match="lat / lon; give --scenario"):
        build(ns("--file", str(tmp_path / "geo.npz")), 0.0)


def test_bad_options_exit_2_in_one_line(capsys, tmp_path: Path):
    assert main(["--file", str(tmp_path / "missing.npz"), "--timeout", "0.5"]) == 2
    assert "does not exist" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["--model", "x.toml", "--spacing", "0"])
    assert exc.value.code == 2
