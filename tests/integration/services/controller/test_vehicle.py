"""VehicleLink against the real simulated ArduSub (sim.loop, sim.emulator) over UDP on 127.0.0.1.

The simulator runs in-process (its fixed-rate loop on a thread, no Zenoh); everything between
the two ends is real MAVLink 2 over real sockets. Conditions are polled with deadlines.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from protocol.mavlink import ardusub as ml_sub
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link
from protocol.mavlink import vehicle as ml_veh
from protocol.net import free_port
from services.controller.vehicle import VehicleLink
from sim.loop import MavlinkVehicle, SimLoop
from tests.support.sim_vehicle import simulated_vehicle

KEY = bytes(range(1, 33))
pace = threading.Event()  # never set: its wait() paces loops that send at a fixed rate


def wait_until(pred: Callable[[], bool], timeout: float, every: Callable[[], None] | None = None) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        if every is not None:
            every()
        pace.wait(0.02)
    return pred()


@dataclass
class Rig:
    link: VehicleLink
    vehicle: MavlinkVehicle
    loop: SimLoop
    sim_port: int
    link_port: int

    def truth(self) -> np.ndarray:
        with self.loop.lock:
            return self.vehicle.world.state.position.copy()

    def counts(self) -> dict[str, int]:
        with self.loop.lock:
            return self.vehicle.stats()


def make_rig(key: bytes | None) -> Iterator[Rig]:
    port = free_port(socket.SOCK_DGRAM)
    link = VehicleLink(f"udpin:127.0.0.1:{port}", signing_key=key, telemetry_hz=20.0)
    link.start()
    try:
        with simulated_vehicle(port, key) as (vehicle, loop, conn):
            assert link.wait_heartbeat(5.0)  # the vehicle has sent, so its UDP socket is bound
            sim_port = conn.port.getsockname()[1]
            yield Rig(link, vehicle, loop, sim_port, port)
    finally:
        link.close()


@pytest.fixture
def rig() -> Iterator[Rig]:
    yield from make_rig(None)


@pytest.fixture
def signed_rig() -> Iterator[Rig]:
    yield from make_rig(KEY)


def udp_send(port: int, data: bytes) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(data, ("127.0.0.1", port))


def test_heartbeat_boots_manual_disarmed(rig: Rig) -> None:
    assert rig.link.wait_heartbeat(5.0)
    hb = rig.link.conn.messages["HEARTBEAT"]
    assert hb.type == ml_link.mav2.MAV_TYPE_SUBMARINE
    assert hb.autopilot == ml_link.mav2.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert hb.custom_mode == 19 and hb.base_mode & ml_link.mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    st = rig.link.state()
    assert st.mode == "MANUAL" and not st.armed
    assert rig.link.target_system == 1 and rig.link.target_component == 1
    assert rig.link.link_ok()


def test_setpoint_ignored_before_guided(rig: Rig) -> None:
    assert rig.link.wait_heartbeat(5.0)
    rig.link.send_velocity((1.0, 0.0, 0.0))
    assert wait_until(lambda: rig.counts().get("setpoint_not_guided_armed", 0) >= 1, 3.0)
    assert rig.vehicle.emulator.setpoint_time == -math.inf


def test_engage_telemetry_motion_and_timeout(rig: Rig) -> None:
    link = rig.link
    assert link.wait_heartbeat(5.0)
    assert link.request_telemetry(time.monotonic() + 5.0) == 0  # what the worker does first
    assert link.engage(timeout=8.0)
    st = link.state()
    assert st.mode == "GUIDED" and st.armed
    assert wait_until(lambda: link.state().have_position, 3.0)
    # all requested telemetry arrives
    for name in ("LOCAL_POSITION_NED", "ATTITUDE", "SYS_STATUS", "SCALED_PRESSURE2", "VFR_HUD",
                 "GLOBAL_POSITION_INT"):
        assert wait_until(lambda n=name: n in link.conn.messages, 3.0), name
    assert link.state().depth == pytest.approx(2.0, abs=1e-3)
    # LOCAL_POSITION_NED at about 20 Hz
    assert rig.vehicle.emulator.intervals[ml_sub.TELEMETRY["LOCAL_POSITION_NED"]] == pytest.approx(0.05)
    # a velocity setpoint east moves the vehicle east
    p0 = rig.truth()
    assert wait_until(lambda: rig.truth()[1] - p0[1] > 0.5, 5.0,
                      every=lambda: link.send_velocity((0.0, 1.0, 0.0)))
    p1 = rig.truth()
    assert abs(p1[0] - p0[0]) < 0.05
    # the telemetry follows the truth
    assert wait_until(lambda: abs(link.state().position[1] - rig.truth()[1]) < 0.2, 2.0)
    assert link.state().velocity[1] > 0.3
    # no more setpoints: after 3 s the vehicle stops commanding (ArduSub's guided timeout)
    last = time.monotonic()
    assert wait_until(lambda: not rig.vehicle.emulator.command(rig.loop.sim_time).any(), 5.0)
    assert time.monotonic() - last > 2.5
    assert wait_until(lambda: np.linalg.norm(rig.vehicle.world.state.water_velocity) < 0.01, 3.0)
    assert link.disarm(timeout=5.0)
    assert not link.state().armed


def test_nan_setpoint_refused_by_link(rig: Rig) -> None:
    assert rig.link.engage(timeout=8.0)
    for bad in ((math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (1.0,)):
        with pytest.raises(ValueError):
            rig.link.send_velocity(bad)
    assert rig.link.stats()["setpoints_refused"] == 3
    assert rig.counts().get("setpoints", 0) == 0


def test_garbage_and_foreign_systems_do_not_crash(rig: Rig) -> None:
    assert rig.link.engage(timeout=8.0)
    stranger = ml_link.Codec(42, 190)
    bad_frame = ml_link.mav2.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, ml_link.mav2.MAV_FRAME_GLOBAL, ml_sub.VELOCITY_ONLY_MASK, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0)
    nan_sp = ml_link.mav2.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, ml_link.mav2.MAV_FRAME_LOCAL_NED, ml_sub.VELOCITY_ONLY_MASK, 0, 0, 0, math.nan,
        0, 0, 0, 0, 0, 0, 0)
    pos_mask = ml_link.mav2.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, ml_link.mav2.MAV_FRAME_LOCAL_NED, 0b110111111000, 5, 5, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    other_target = ml_comp.velocity_setpoint(7, 1, (1.0, 0.0, 0.0))
    unknown_cmd = ml_comp.command_long(1, 1, 31000, (1, 2, 3))
    for data in (stranger.encode(bad_frame), stranger.encode(nan_sp), stranger.encode(pos_mask),
                 stranger.encode(other_target), stranger.encode(unknown_cmd)):
        udp_send(rig.sim_port, data)
        udp_send(rig.link_port, data)
    udp_send(rig.link_port, stranger.encode(ml_veh.vehicle_heartbeat("GUIDED", False)))
    assert wait_until(lambda: rig.counts().get("setpoint_rejected", 0) >= 3
                      and rig.counts().get("wrong_target", 0) >= 1
                      and rig.counts().get("ack_unsupported", 0) >= 1, 3.0), rig.counts()
    assert wait_until(lambda: rig.link.stats().get("foreign_system", 0) >= 6, 3.0), rig.link.stats()
    # garbage (a byte stream parser may lose the packets that follow a false frame start): from
    # another address the link drops it unparsed; from the vehicle's own address it is parsed
    dropped = rig.link.stats().get("foreign_address", 0)
    garbage = (b"\xfd\x09\x00\x00garbage", b"\x00" * 300, bytes(range(256)) * 2)
    for data in garbage:
        udp_send(rig.sim_port, data)
        udp_send(rig.link_port, data)
        rig.vehicle.conn.port.sendto(data, ("127.0.0.1", rig.link_port))  # type: ignore[attr-defined]
    assert wait_until(lambda: rig.counts().get("bad_data", 0) >= 1, 3.0), rig.counts()
    assert wait_until(lambda: rig.link.stats().get("bad_data", 0) >= 1, 3.0), rig.link.stats()
    assert wait_until(lambda: rig.link.stats().get("foreign_address", 0) >= dropped + len(garbage), 3.0)
    assert not rig.vehicle.emulator.command(rig.loop.sim_time).any()
    # both ends still work
    hb = rig.link.stats()["heartbeats"]
    assert wait_until(lambda: rig.link.stats()["heartbeats"] > hb, 3.0)
    assert rig.link.state().armed and rig.link.state().mode == "GUIDED"
    assert rig.counts().get("handler_errors", 0) == 0


def test_params(rig: Rig) -> None:
    assert rig.link.wait_heartbeat(5.0)
    gcs = ml_link.Codec(255, 190)
    read = ml_link.mav2.MAVLink_param_request_read_message(1, 1, b"MAV_SYSID", -1)
    udp_send(rig.sim_port, gcs.encode(read))
    assert wait_until(lambda: "PARAM_VALUE" in rig.link.conn.messages, 3.0)
    pv = rig.link.conn.messages["PARAM_VALUE"]
    assert ml_sub.param_id(pv.param_id) == "MAV_SYSID" and pv.param_value == 1.0
    assert pv.param_type == ml_sub.PARAM_INT16 and pv.param_index == ml_sub.PARAM_INDEX_BY_NAME


def test_signing_refuses_unsigned_and_replayed(signed_rig: Rig) -> None:
    rig = signed_rig
    assert rig.link.engage(timeout=8.0)
    p0 = rig.truth()
    spoof = ml_link.Codec(255, 191)  # even with the controller's own ids, but unsigned
    for _ in range(20):
        udp_send(rig.sim_port, spoof.encode(ml_comp.velocity_setpoint(1, 1, (2.0, 0.0, 0.0))))
    assert wait_until(lambda: rig.counts().get("refused_signature", 0) >= 20, 3.0), rig.counts()
    assert rig.counts().get("setpoints", 0) == 0
    assert np.linalg.norm(rig.truth() - p0) < 0.01
    # a correctly signed packet is accepted once; its replay is refused
    signer = ml_link.Codec(200, 191, signing_key=KEY, unix_time=time.time())
    packet = signer.encode(ml_comp.velocity_setpoint(1, 1, (0.0, 0.0, 0.0)))
    udp_send(rig.sim_port, packet)
    assert wait_until(lambda: rig.counts().get("setpoints", 0) == 1, 3.0), rig.counts()
    refused = rig.counts()["refused_signature"]
    udp_send(rig.sim_port, packet)
    assert wait_until(lambda: rig.counts()["refused_signature"] == refused + 1, 3.0)
    assert rig.counts()["setpoints"] == 1
    # the signed controller still drives the vehicle
    assert wait_until(lambda: rig.truth()[0] - p0[0] > 0.3, 5.0,
                      every=lambda: rig.link.send_velocity((1.0, 0.0, 0.0)))


def test_statustext_chunks_joined_and_acks_for_others_ignored() -> None:
    link = VehicleLink(f"udpin:127.0.0.1:{free_port(socket.SOCK_DGRAM)}")  # not started: fed directly
    try:
        codec = ml_link.Codec(1, 1)

        def feed(msg: ml_link.Message) -> None:
            for m in codec.decode(codec.encode(msg)):
                link._handle(m, ("127.0.0.1", 9))

        feed(ml_veh.vehicle_heartbeat("MANUAL", False))
        first = "PreArm: this text is longer than fifty characters,"
        assert len(first) >= 50
        feed(ml_veh.statustext(4, first[:50], chunk_id=7, chunk_seq=0))
        assert link.take_texts() == []
        feed(ml_veh.statustext(4, " so it came in two chunks", chunk_id=7, chunk_seq=1))
        feed(ml_veh.statustext(6, "ArduPilot Ready"))
        texts = [(sev, text) for _, sev, text in link.take_texts()]
        assert texts == [(4, first[:50] + " so it came in two chunks"), (6, "ArduPilot Ready")]
        feed(ml_veh.command_ack(176, 0, 255, 190))  # the ground station's
        assert link.stats().get("acks_for_others") == 1
        feed(ml_veh.command_ack(176, 4, 1, 191))
        with link._lock:
            assert link.session.acks[176][0] == 4
    finally:
        link.close()


def test_servo_outputs_and_dvl_water_track_reach_the_state() -> None:
    link = VehicleLink(f"udpin:127.0.0.1:{free_port(socket.SOCK_DGRAM)}")  # not started: fed directly
    try:
        codec = ml_link.Codec(1, 1)

        def feed(msg: ml_link.Message) -> None:
            for m in codec.decode(codec.encode(msg)):
                link._handle(m, ("127.0.0.1", 9))

        feed(ml_veh.vehicle_heartbeat("GUIDED", True))
        assert link.state().motor_pwm is None and link.state().dvl_water_velocity is None
        feed(ml_veh.attitude(0, 0.0, 0.0, math.pi / 2))  # heading east
        feed(ml_link.mav2.MAVLink_servo_output_raw_message(1, 0, *([1500, 1620] + [1500] * 6 + [0] * 8)))
        feed(ml_link.mav2.MAVLink_debug_vect_message(b"DVL_WATER", 0, 0.8, 0.0, 0.0))
        st = link.state()
        assert st.motor_pwm == (1500, 1620, 1500, 1500, 1500, 1500, 1500, 1500)
        assert st.dvl_water_velocity == pytest.approx((0.0, 0.8, 0.0), abs=1e-6)  # float32 on the wire
        with link._lock:
            link.session.dvl_time -= 0.6  # older than 0.5 s: the DVL lost water lock
        assert link.state().dvl_water_velocity is None
    finally:
        link.close()


def test_only_the_vehicle_is_parsed_and_a_restart_at_a_new_address_is_noticed() -> None:
    """Once the vehicle's address is known, datagrams from elsewhere are dropped unparsed (even
    the vehicle's own system id without a HEARTBEAT), but a HEARTBEAT of the vehicle from a new
    address (here after another message in the same datagram) moves the link there."""
    port = free_port(socket.SOCK_DGRAM)
    link = VehicleLink(f"udpin:127.0.0.1:{port}")
    old, new = (socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2))
    vehicle, stranger = ml_link.Codec(1, 1), ml_link.Codec(9, 1)
    try:
        for s in (old, new):
            s.bind(("127.0.0.1", 0))
            s.settimeout(2.0)
        link.start()
        heartbeat = ml_veh.vehicle_heartbeat("GUIDED", True)
        old.sendto(vehicle.encode(heartbeat), ("127.0.0.1", port))
        assert link.wait_heartbeat(3.0)
        assert link.vehicle_address == old.getsockname()
        epoch = link.epoch
        position = vehicle.encode(ml_veh.local_position_ned(0, (5.0, 6.0, 7.0), (0.0, 0.0, 0.0)))
        new.sendto(position, ("127.0.0.1", port))  # the vehicle's id, no HEARTBEAT: dropped
        new.sendto(stranger.encode(heartbeat) * 3000, ("127.0.0.1", port))  # 63 kB: dropped unparsed
        assert wait_until(lambda: link.stats().get("foreign_address", 0) >= 2, 3.0), link.stats()
        assert link.stats().get("foreign_system", 0) == 1
        assert link.state().position == (0.0, 0.0, 0.0) and link.vehicle_address == old.getsockname()
        new.sendto(position + vehicle.encode(heartbeat), ("127.0.0.1", port))  # restarted, elsewhere
        assert wait_until(lambda: link.vehicle_address == new.getsockname(), 3.0), link.stats()
        assert link.stats()["address_changes"] == 1 and link.epoch == epoch + 1
        link.send_velocity((0.5, 0.0, 0.0))
        codec = ml_link.Codec(255, 1)
        for _ in range(5):  # the link's own 1 Hz HEARTBEAT may come first
            got = codec.decode(new.recvfrom(65535)[0])
            if got and got[0].get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                break
        target = ml_veh.parse_velocity_target(got[0])
        assert target.frame == ml_link.mav2.MAV_FRAME_LOCAL_NED and target.velocity == (0.5, 0.0, 0.0)
    finally:
        link.close()
        old.close()
        new.close()
