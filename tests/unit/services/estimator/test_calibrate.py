"""services/estimator/calibrate.py without a vehicle: arguments and --refit of recorded samples."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.estimator import calibrate
from services.estimator import thrust_model as tm

DATA = Path(__file__).resolve().parents[3] / "data/ardusub/calibration_samples.jsonl"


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


def test_the_link_reads_the_vehicle_through_the_session():
    """Messages reach the tool's Link as the session's events (no socket: fed directly)."""
    from protocol.mavlink import link as ml_link
    from protocol.mavlink import vehicle as ml_veh

    def wire(msg, system=1):
        codec = ml_link.Codec(system, 1)
        (out,) = codec.decode(codec.encode(msg))
        return out

    samples, truth = [], []
    link = calibrate.Link("udpin:127.0.0.1:0", clock=lambda: 5.0, on_sample=samples.append,
                          on_sim_state=truth.append)
    assert link.target == 0 and link.pwm is None and link.velocity is None and link.attitude is None
    link._dispatch(wire(ml_veh.vehicle_heartbeat("MANUAL", False)))  # the session finds the vehicle
    link._dispatch(wire(ml_link.mav2.MAVLink_servo_output_raw_message(0, 0, *([1500, 1600] * 3 + [0] * 10))))
    link._dispatch(wire(ml_veh.attitude(0, 0.0, 0.0, 0.5)))
    link._dispatch(wire(ml_veh.local_position_ned(0, (1.0, 2.0, 3.0), (0.5, 0.0, 0.0))))
    link._dispatch(wire(ml_veh.command_ack(176, 0, 255, 191)))
    link._dispatch(wire(ml_veh.statustext(4, "PreArm: EKF not started")))
    link._dispatch(wire(ml_link.mav2.MAVLink_sim_state_message(1, 0, 0, 0, 0, 0, 0.5, *[0] * 6, 47.0, 8.0,
                                                               -1.0, 0, 0, 0.25, 0.0, 0.0)))
    link._dispatch(wire(ml_veh.local_position_ned(0, (9.0, 9.0, 9.0), (9.0, 9.0, 9.0)), system=7))  # not it
    assert link.target == 1 and link.pwm == (1500, 1600) * 3 and link.attitude == (0.0, 0.0, 0.5)
    assert link.position == (1.0, 2.0, 3.0) and link.velocity == (0.5, 0.0, 0.0) and samples == [link]
    assert link.session.acks == {176: (0, 5.0)} and link.texts == ["PreArm: EKF not started"]
    assert [ev.velocity for ev in truth] == [(0.25, 0.0, 0.0)]

