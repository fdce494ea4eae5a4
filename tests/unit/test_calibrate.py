"""services/estimator/calibrate.py without a vehicle: arguments and --refit of recorded samples."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.estimator import calibrate
from services.estimator import thrust_model as tm

DATA = Path(__file__).resolve().parents[1] / "data/ardusub/calibration_samples.jsonl"


def test_legs_cover_forward_lateral_diagonal_both_ways_at_three_speeds():
    assert len(calibrate.LEGS) == 18
    speeds = sorted({round((n * n + e * e) ** 0.5, 6) for n, e, _ in calibrate.LEGS})
    assert speeds == [0.3, 0.6, 1.0]
    assert (1.0, 0.0, 0.0) in calibrate.LEGS and (0.0, -1.0, 0.0) in calibrate.LEGS


def test_refit_writes_the_shipped_model(tmp_path):
    out = tmp_path / "m.toml"
    assert calibrate.main(["--refit", str(DATA), "--out", str(out)]) == 0
    got, shipped = tm.load(str(out)), tm.load(str(tm.DEFAULT_MODEL))
    assert got.drag == pytest.approx(shipped.drag, rel=1e-6) and got.samples == shipped.samples


@pytest.mark.parametrize("argv", [["--out", "x", "--window", "20"], ["--out", "x", "--rate", "0"], []])
def test_bad_arguments_exit_2(argv):
    with pytest.raises(SystemExit) as e:
        calibrate.main(argv)
    assert e.value.code == 2
