"""services.dvl.feed: what the DVL client sends ArduSub's EKF (as BlueOS's DVL extension does):
position delta = velocity x time delta, attitude delta between reports, confidence from the
figure of merit, the altitude as a downward rangefinder; nothing from invalid or water-track
reports; another feeder stops it for good, said once."""

from __future__ import annotations

import math

import pytest

from protocol import dvl as wl
from protocol.mavlink import companion as ml_comp
from services.dvl.feed import Feeder, confidence
from tests.unit.protocol.test_dvl import VELOCITY, WATER_SEARCHING


def report(text: str = VELOCITY, **replace: str) -> wl.VelocityReport:
    for a, b in replace.items():
        text = text.replace(a, b)
    r = wl.parse_report(text)
    assert isinstance(r, wl.VelocityReport)
    return r


def test_position_delta_of_a_valid_bottom_track():
    f = Feeder(1, ml_comp.DVL_COMPONENT)
    r = report(**{'"vx": -3.713480691658333e-05': '"vx": 0.5', '"time": 106.3935775756836': '"time": 200.0'})
    d = f.delta(r)
    assert d is not None and d.time_delta_usec == 200_000
    assert d.position_delta == pytest.approx((0.1, 5.703703573090024e-05 * 0.2, 2.4990416932269e-05 * 0.2))
    assert d.angle_delta == (0.0, 0.0, 0.0)  # no attitude yet
    assert d.confidence == pytest.approx(100.0 * (1 - 0.00016016385052353144 / 0.4))
    assert f.distance_cm(r) == 49  # 0.495 m
    # the attitude changed between two reports: its delta, wrapped to (-pi, pi]
    f.attitude(0.0, 0.0, math.pi - 0.05)
    f.delta(r)
    f.attitude(0.01, -0.02, -math.pi + 0.05)
    d2 = f.delta(r)
    assert d2 is not None and d2.angle_delta == pytest.approx((0.01, -0.02, 0.1))
    assert f.fed == 3 and f.skipped == 0
    msg = ml_comp.vision_position_delta(1, d2.time_delta_usec, d2.angle_delta, d2.position_delta,
                                        d2.confidence)
    assert msg.get_type() == "VISION_POSITION_DELTA" and msg.time_delta_usec == 200_000
    ds = ml_comp.distance_sensor(5, 49)
    assert (ds.current_distance, ds.min_distance, ds.max_distance, ds.orientation) == (49, 5, 5000, 25)


def test_nothing_from_an_invalid_or_water_track_report_or_a_gap():
    f = Feeder(1, ml_comp.DVL_COMPONENT)
    assert f.delta(report(**{'"velocity_valid": true': '"velocity_valid": false'})) is None
    assert f.delta(report(WATER_SEARCHING, **{'"velocity_valid": false': '"velocity_valid": true'})) is None
    assert f.delta(report(**{'"time": 106.3935775756836': '"time": 2500.0'})) is None  # a 2.5 s gap
    assert f.distance_cm(report(**{'"altitude": 0.4949815273284912': '"altitude": 0.02'})) is None
    assert f.skipped == 3 and f.fed == 0
    assert confidence(0.0) == 100.0 and confidence(0.4) == 0.0 and confidence(3.0) == 0.0


def test_another_feeder_stops_it_for_good():
    f = Feeder(1, ml_comp.DVL_COMPONENT)
    assert f.other_feeder(1, ml_comp.DVL_COMPONENT, "VISION_POSITION_DELTA") is None  # its own echo
    why = f.other_feeder(1, 240, "VISION_POSITION_DELTA")
    assert why is not None and "component 240" in why and "feed_autopilot = false" in why
    assert f.other_feeder(1, 240, "VISION_POSITION_DELTA") is None  # said once
    assert f.delta(report()) is None and f.distance_cm(report()) is None


def test_a_heading_offset_turns_the_displacement_back_by_the_autopilots_heading_error():
    """The autopilot believes a heading 1 deg clockwise of the true one: a displacement fed as
    measured would be put 1 deg clockwise of where the vehicle went; turned back by the offset, the
    EKF's rotation by its own heading puts it on the true track (0.5 m/s forward for 0.2 s)."""
    delta = math.radians(1.0)
    r = report(**{'"vx": -3.713480691658333e-05': '"vx": 0.5', '"vy": 5.703703573090024e-05': '"vy": 0.0',
                  '"time": 106.3935775756836': '"time": 200.0'})
    plain, aligned = Feeder(1, ml_comp.DVL_COMPONENT), Feeder(1, ml_comp.DVL_COMPONENT, heading_offset=delta)
    d0, d1 = plain.delta(r), aligned.delta(r)
    assert d0 is not None and d1 is not None
    assert d0.position_delta[:2] == pytest.approx((0.1, 0.0))
    assert d1.position_delta[:2] == pytest.approx((0.1 * math.cos(delta), -0.1 * math.sin(delta)))
    assert d1.position_delta[2] == d0.position_delta[2]
    yaw_true = math.radians(30.0)
    yaw_ekf = yaw_true + delta  # the EKF rotates the body displacement by its heading
    f, rt = d1.position_delta[:2]
    north = f * math.cos(yaw_ekf) - rt * math.sin(yaw_ekf)
    east = f * math.sin(yaw_ekf) + rt * math.cos(yaw_ekf)
    assert (north, east) == pytest.approx((0.1 * math.cos(yaw_true), 0.1 * math.sin(yaw_true)))
    for bad in (math.nan, math.radians(31.0)):
        with pytest.raises(ValueError, match="heading_offset"):
            Feeder(1, ml_comp.DVL_COMPONENT, heading_offset=bad)
