"""protocol.vehicle_session: literal MAVLink messages in, exact events and messages to send out."""

from __future__ import annotations

import dataclasses
import math

import pytest

from protocol import vehicle_session as vs
from protocol.mavlink import ardusub as ml_sub
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link
from protocol.mavlink import vehicle as ml_veh

mav2 = ml_link.mav2
A, B = ("127.0.0.1", 14550), ("127.0.0.1", 14551)  # where the vehicle's datagrams come from
VEHICLE, STRANGER = ml_link.Codec(1, 1), ml_link.Codec(9, 1)


def wire(msg: ml_link.Message, codec: ml_link.Codec = VEHICLE) -> ml_link.Message:
    """``msg`` as the session gets it: packed by ``codec``'s system and parsed again (no socket)."""
    (out,) = codec.decode(codec.encode(msg))
    return out


def heartbeat(mode: str = "MANUAL", armed: bool = False) -> ml_link.Message:
    return wire(mav2.MAVLink_heartbeat_message(mav2.MAV_TYPE_SUBMARINE, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                               ml_sub.base_mode(mode, armed), ml_sub.SUB_MODES[mode],
                                               mav2.MAV_STATE_STANDBY, 3))


def found(now: float = 0.0) -> vs.VehicleSession:
    s = vs.VehicleSession()
    s.handle(heartbeat(), now, A)
    return s


def test_the_first_submarine_heartbeat_finds_the_vehicle() -> None:
    s = vs.VehicleSession()
    assert s.handle(wire(ml_veh.local_position_ned(0, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0))), 0.0, A) == []
    assert s.handle(wire(ml_comp.companion_heartbeat(), STRANGER), 0.0, A) == []  # not a submarine
    assert s.counts == {"before_vehicle": 2}
    assert s.handle(heartbeat(), 1.0, A) == [
        vs.VehicleFound(system=1, component=1, address=A), vs.LinkUp(epoch=1),
        vs.ModeChanged(old="UNKNOWN", new="MANUAL"), vs.Heartbeat(mode="MANUAL", armed=False)]
    assert (s.target_system, s.target_component, s.vehicle_address, s.epoch) == (1, 1, A, 1)
    assert s.handle(heartbeat("GUIDED", True), 2.0, A) == [
        vs.ModeChanged(old="MANUAL", new="GUIDED"), vs.ArmingChanged(armed=True),
        vs.Heartbeat(mode="GUIDED", armed=True)]
    assert s.handle(heartbeat("GUIDED", True), 3.0, A) == [vs.Heartbeat(mode="GUIDED", armed=True)]
    assert (s.hb_count, s.hb_time, s.mode, s.armed) == (3, 3.0, "GUIDED", True)


def test_other_systems_are_counted_and_ignored() -> None:
    s = found()
    assert s.handle(wire(ml_veh.local_position_ned(0, (5.0, 5.0, 5.0), (1.0, 1.0, 1.0)), STRANGER), 1.0,
                    B) == []
    assert s.counts["foreign_system"] == 1 and s.position == (0.0, 0.0, 0.0)


def test_a_loss_and_a_new_address_start_a_new_epoch() -> None:
    s = found(0.0)
    assert vs.LinkUp(epoch=2) not in s.handle(heartbeat(), 3.0, A)  # 3 s: not longer than the timeout
    assert s.handle(heartbeat(), 6.5, A)[0] == vs.LinkUp(epoch=2)  # 3.5 s without: lost, then back
    assert s.handle(heartbeat(), 7.0, B)[0] == vs.VehicleMoved(address=B)
    assert (s.epoch, s.vehicle_address, s.counts["address_changes"]) == (3, B, 1)
    assert s.link_ok(10.0) and not s.link_ok(10.01)


def test_telemetry_events() -> None:
    s = found()
    assert s.handle(wire(ml_veh.local_position_ned(0, (1.5, -2.0, 3.25), (0.5, 0.25, -0.125))), 1.0) == [
        vs.Position(position=(1.5, -2.0, 3.25), velocity=(0.5, 0.25, -0.125))]
    assert s.handle(wire(ml_veh.attitude(0, 0.0, 0.0, 0.0)), 1.0) == [vs.Attitude(attitude=(0.0, 0.0, 0.0))]
    pwm = [1500, 1620, 1500, 1500, 1500, 1500, 1100, 1900] + [0] * 8
    assert s.handle(wire(mav2.MAVLink_servo_output_raw_message(1, 0, *pwm)), 1.0) == [
        vs.MotorOutputs(pwm=(1500, 1620, 1500, 1500, 1500, 1500, 1100, 1900))]
    assert s.handle(wire(mav2.MAVLink_debug_vect_message(b"DVL_WATER", 0, 0.5, -0.25, 0.0)), 1.0) == [
        vs.WaterTrack(velocity=(0.5, -0.25, 0.0))]
    assert s.handle(wire(mav2.MAVLink_debug_vect_message(b"OTHER", 0, 0.5, 0.0, 0.0)), 1.0) == []
    (depth,) = s.handle(wire(mav2.MAVLink_scaled_pressure2_message(0, 1111.25, 0.0, 1500)), 1.0)
    assert depth == vs.Depth(depth=(111125.0 - ml_sub.P_ATM) / (ml_sub.FRESH_WATER * ml_sub.G))
    assert s.handle(wire(ml_veh.typed_param_value("FS_GCS_ENABLE", 1.0, ml_sub.PARAM_REAL32, 3, 900)),
                    1.0) == [
        vs.ParamValue(name="FS_GCS_ENABLE", value=1.0)]
    assert s.handle(wire(ml_veh.local_position_ned(0, (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0))), 1.0) == []
    assert s.counts["non_finite"] == 1
    st = s.state(1.5, stamp=1234.0)
    assert st == vs.VehicleState(stamp=1234.0, position=(1.5, -2.0, 3.25), velocity=(0.5, 0.25, -0.125),
                                 attitude=(0.0, 0.0, 0.0), depth=depth.depth, armed=False, mode="MANUAL",
                                 heartbeat_age=1.5, have_position=True,
                                 motor_pwm=(1500, 1620, 1500, 1500, 1500, 1500, 1100, 1900),
                                 dvl_water_velocity=(0.5, -0.25, 0.0), position_age=0.5)
    assert s.state(1.51, stamp=1234.0).dvl_water_velocity is None  # older than 0.5 s: no water lock


def sim_state(alt: float, vn: float) -> ml_link.Message:
    return wire(mav2.MAVLink_sim_state_message(1, 0, 0, 0, 0.0, 0.0, 0.5, 0, 0, 0, 0, 0, 0, 47.0, 8.0, alt,
                                               0, 0, vn, -0.25, 0.125, lat_int=470000001, lon_int=80000002))


def test_sim_state_is_the_sitl_truth_and_non_finite_is_refused() -> None:
    s = found()
    assert s.handle(sim_state(-1.5, 0.5), 1.0) == [
        vs.SimState(latitude_e7=470000001, longitude_e7=80000002, altitude=-1.5, velocity=(0.5, -0.25, 0.125),
                    yaw=0.5)]
    assert s.handle(sim_state(math.nan, 0.5), 1.0) == [] and s.handle(sim_state(0.0, math.inf), 1.0) == []
    assert s.counts["non_finite"] == 2


def test_the_water_track_is_rotated_by_the_last_attitude() -> None:
    s = found()
    s.handle(wire(ml_veh.attitude(0, 0.0, 0.0, math.pi / 2)), 1.0)  # heading east
    (w,) = s.handle(wire(mav2.MAVLink_debug_vect_message(b"DVL_WATER", 0, 0.5, 0.0, 0.0)), 1.0)
    assert w.velocity == pytest.approx((0.0, 0.5, 0.0), abs=1e-7)


def test_statustext_chunks_are_joined() -> None:
    s = found()
    first = "PreArm: this text is longer than fifty characters,"[:50]
    assert s.handle(wire(ml_veh.statustext(4, first, chunk_id=7, chunk_seq=0)), 1.0) == []
    assert s.handle(wire(ml_veh.statustext(4, " so it came in two chunks", chunk_id=7, chunk_seq=1)),
                    1.25) == [
        vs.StatusText(time=1.25, severity=4, text=first + " so it came in two chunks")]
    assert s.handle(wire(ml_veh.statustext(6, "ArduPilot Ready")), 2.0) == [
        vs.StatusText(time=2.0, severity=6, text="ArduPilot Ready")]
    assert s.take_texts() == [(1.25, 4, first + " so it came in two chunks"), (2.0, 6, "ArduPilot Ready")]
    assert s.take_texts() == []
    assert s.reason(1.2, 1.5) == first + " so it came in two chunks"  # the most severe of the window
    assert s.reason(2.5, 3.0) is None


def test_ekf_origin_once_per_change() -> None:
    s = found()
    msg = wire(ml_veh.gps_global_origin(47.5, 8.25, 400.0))
    assert s.handle(msg, 1.0) == [vs.EkfOrigin(latitude=47.5, longitude=8.25, altitude=400.0)]
    assert s.handle(msg, 2.0) == [] and s.origin == (47.5, 8.25, 400.0)
    assert s.handle(wire(mav2.MAVLink_gps_global_origin_message(91 * 10**7, 0, 0, 0)), 3.0) == []
    assert s.origin == (47.5, 8.25, 400.0)


def test_acks_of_other_senders_are_ignored() -> None:
    s = found()
    assert s.handle(wire(ml_veh.command_ack(176, 0, 255, 190)), 1.0) == []
    assert s.counts["acks_for_others"] == 1
    assert s.handle(wire(ml_veh.command_ack(176, 4, 1, 191)), 1.0) == [vs.CommandAck(command=176, result=4)]
    assert s.acks == {176: (4, 1.0)}


def test_bad_data_is_counted() -> None:
    s = vs.VehicleSession()
    assert s.handle(mav2.MAVLink_bad_data(b"\x01", "invalid MAVLink prefix"), 0.0) == []
    assert s.handle(mav2.MAVLink_bad_data(b"\x02", "Invalid signature"), 0.0) == []
    assert s.counts == {"bad_data": 1, "refused_signature": 1}


def build(confirmation: int) -> ml_link.Message:
    return ml_comp.set_mode_command(1, 1, "GUIDED", confirmation=confirmation)


def test_companion_heartbeat_once_the_vehicle_is_known() -> None:
    s = vs.VehicleSession()
    assert s.due(0.0) == [] and s.next_due() == math.inf
    s.handle(heartbeat(), 0.0, A)
    (hb,) = s.due(0.0)
    assert (hb.get_type(), hb.type, hb.autopilot) == ("HEARTBEAT", mav2.MAV_TYPE_ONBOARD_CONTROLLER,
                                                       mav2.MAV_AUTOPILOT_INVALID)
    assert s.due(0.99) == [] and s.next_due() == 1.0
    assert [m.get_type() for m in s.due(1.0)] == ["HEARTBEAT"]


def test_a_command_is_retried_until_its_ack() -> None:
    s = found()
    s.due(0.0)  # the HEARTBEAT
    s.begin_command(mav2.MAV_CMD_DO_SET_MODE, build, deadline=10.0)
    assert s.next_due() == -math.inf  # the first attempt goes at once
    (first,) = s.due(0.0)
    assert (first.command, first.confirmation, first.param2) == (mav2.MAV_CMD_DO_SET_MODE, 0, 4.0)
    assert s.due(0.49) == [] and s.next_due() == 0.5
    (second,) = s.due(0.5)  # no ACK within 0.5 s
    assert second.confirmation == 1 and s.counts["ack_timeouts"] == 1
    s.handle(wire(ml_veh.command_ack(mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_RESULT_IN_PROGRESS, 1, 191)), 0.6)
    (third,) = s.due(0.6)  # in progress: the next attempt at once, not a timeout
    assert third.confirmation == 2 and s.counts["ack_timeouts"] == 1
    s.handle(wire(ml_veh.command_ack(mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_RESULT_DENIED, 1, 191)), 0.7)
    assert s.command_done(mav2.MAV_CMD_DO_SET_MODE) and s.due(0.7) == []
    assert s.command_result(mav2.MAV_CMD_DO_SET_MODE) == mav2.MAV_RESULT_DENIED
    assert s.reason_until(mav2.MAV_CMD_DO_SET_MODE, 5.0) == pytest.approx(0.7 + vs.REASON_WAIT)


def test_a_command_without_answer_gives_up_after_its_attempts_or_deadline() -> None:
    s = found()
    s.due(0.0)
    s.begin_command(mav2.MAV_CMD_DO_SET_MODE, build, deadline=10.0)
    sent = [m.confirmation for t in (0.0, 0.5, 1.0, 1.5, 2.0, 2.5) for m in s.due(t)
            if m.get_type() != "HEARTBEAT"]
    assert sent == [0, 1, 2, 3, 4] and s.counts["ack_timeouts"] == 5
    assert s.command_done(mav2.MAV_CMD_DO_SET_MODE) and s.command_result(mav2.MAV_CMD_DO_SET_MODE) is None
    s.begin_command(mav2.MAV_CMD_DO_SET_MODE, build, deadline=3.2)
    assert len(s.due(3.0)) == 2  # the HEARTBEAT and the first attempt
    assert s.due(3.2) == [] and s.command_result(mav2.MAV_CMD_DO_SET_MODE) is None  # the deadline
    t = vs.VehicleSession()  # no vehicle yet: nothing to send it to
    t.begin_command(mav2.MAV_CMD_DO_SET_MODE, build, deadline=10.0)
    assert t.due(0.0) == [] and t.command_done(mav2.MAV_CMD_DO_SET_MODE)


def test_preflight() -> None:
    s = found(0.0)
    s.handle(wire(ml_veh.typed_param_value("MAV_GCS_SYSID", 255.0, ml_sub.PARAM_REAL32, 1, 900)), 0.5)
    assert s.preflight(0.5) == {"heartbeat": True, "position_valid": False, "ekf_origin": None,
                                "guided_accepted": None, "armed": False, "fs_gcs_enable": None,
                                "fs_pilot_input": None, "gcs_sysid": 255.0, "source": [1, 191]}


def test_events_are_frozen_and_keyword_only() -> None:
    e = vs.CommandAck(command=176, result=0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.result = 4  # type: ignore[misc]
    with pytest.raises(TypeError):
        vs.CommandAck(176, 0)  # type: ignore[misc]


def ekf_report(flags: int, vel: float, pos: float) -> ml_link.Message:
    return wire(mav2.MAVLink_ekf_status_report_message(flags, vel, pos, 0.05, 0.008, 0.0, 0.0))


def test_ekf_status_report_is_an_event_and_in_the_state_while_fresh() -> None:
    s = found()
    # the report ArduSub SITL sent at boot (flags 167: constant-position mode), values as measured
    (ev,) = s.handle(ekf_report(167, 0.0, 0.0101), 1.0, A)
    assert ev == vs.EkfStatus(flags=167, velocity_variance=0.0, pos_horiz_variance=pytest.approx(0.0101),
                              pos_vert_variance=pytest.approx(0.05), compass_variance=pytest.approx(0.008),
                              terrain_alt_variance=0.0)
    assert s.state(1.0 + vs.EKF_MAX_AGE, 0.0).ekf == ev
    assert s.state(1.1 + vs.EKF_MAX_AGE, 0.0).ekf is None  # stale: the EKF's health is unknown


@pytest.mark.parametrize("bad", [math.nan, math.inf, -0.1])
def test_a_non_finite_or_negative_ekf_ratio_is_refused_and_changes_nothing(bad: float) -> None:
    s = found()
    s.handle(ekf_report(831, 0.0, 0.02), 1.0, A)
    assert s.handle(ekf_report(831, 0.0, bad), 1.1, A) == []
    assert s.counts["non_finite"] == 1
    assert s.ekf is not None and s.ekf.pos_horiz_variance == pytest.approx(0.02)
    assert vs.parse_ekf_status(object()) is None


def test_the_controller_asks_for_ekf_status_report_and_may_do_without() -> None:
    plan = vs.telemetry_plan(20.0)
    assert plan["EKF_STATUS_REPORT"] == 1.0 / vs.EKF_STATUS_HZ
    assert "EKF_STATUS_REPORT" in vs.OPTIONAL_TELEMETRY
    msg = ml_veh.ekf_status_report(831, 0.0, 0.01, 0.05, 0.008)
    assert (msg.flags, msg.pos_horiz_variance) == (831, pytest.approx(0.01))
    with pytest.raises(ml_link.MavlinkError):
        ml_veh.ekf_status_report(831, math.nan, 0.01, 0.05, 0.008)
