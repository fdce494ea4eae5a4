"""VehicleLink.engage against a scripted vehicle over UDP on 127.0.0.1 that answers the arm command with
its COMMAND_ACK and its HEARTBEAT (armed, GUIDED) in one datagram and sends no HEARTBEAT after: that
HEARTBEAT confirms the engagement (it came after the arm command was sent), there is no second one to
wait for."""

from __future__ import annotations

import select
import socket
import threading

from protocol.mavlink import link as ml_link
from protocol.mavlink import vehicle as ml_veh
from protocol.net import free_port
from services.controller.vehicle import VehicleLink

mav2 = ml_link.mav2


def test_the_heartbeat_beside_the_arm_ack_confirms_the_engagement() -> None:
    port = free_port(socket.SOCK_DGRAM)
    link = VehicleLink(f"udpin:127.0.0.1:{port}")
    link.start()
    codec = ml_link.Codec(1, 1)
    stop = threading.Event()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    dst = ("127.0.0.1", port)
    state = {"mode": "MANUAL", "armed": False}

    def vehicle() -> None:
        while not stop.is_set():
            ready, _, _ = select.select([sock], [], [], 0.05)
            if not ready:
                continue
            data, _ = sock.recvfrom(65535)
            for m in codec.decode(data):
                if m.get_type() != "COMMAND_LONG":
                    continue
                if m.command == mav2.MAV_CMD_DO_SET_MODE:
                    state["mode"] = "GUIDED"
                elif m.command == mav2.MAV_CMD_COMPONENT_ARM_DISARM:
                    state["armed"] = m.param1 == 1.0
                ack = codec.encode(ml_veh.command_ack(m.command, mav2.MAV_RESULT_ACCEPTED, 1, 191))
                hb = codec.encode(ml_veh.vehicle_heartbeat(state["mode"], state["armed"]))
                sock.sendto(ack + hb, dst)  # one datagram: the answer and the new state

    th = threading.Thread(target=vehicle, daemon=True)
    try:
        sock.sendto(codec.encode(ml_veh.vehicle_heartbeat("MANUAL", False)), dst)  # the only periodic one
        assert link.wait_heartbeat(5.0)
        th.start()
        outcome = link.engage(timeout=3.0)
        assert outcome.ok and outcome.step == "done", outcome
        st = link.state()
        assert st.armed and st.mode == "GUIDED"
        assert link.session.hb_count == 3  # the first, GUIDED's, the arm's: no other came
    finally:
        stop.set()
        th.join(timeout=2.0)
        sock.close()
        link.close()
    assert not th.is_alive()
