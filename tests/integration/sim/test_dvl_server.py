"""The simulator's DVL on a real TCP socket, in process (sim.dvl_server polled as the simulator's
loop does): reports stream to every client at the A50's rate; each command line gets one response;
a malformed or unknown command is refused with its reason and changes nothing; a client that goes
away is dropped and the others keep their stream."""

from __future__ import annotations

import json
import socket
import time

import numpy as np

from protocol import dvl as wl
from protocol.scenario import parse_scenario
from sim.dvl import DvlConfig, Seabed, SimDvl
from sim.dvl_server import DvlServer
from sim.service import build_world

DOC = {"map": {"size": [30, 30]}, "vehicle": {"start": [10.0, 10.0]}, "current": {"speed": 0.2},
       "sim": {"depth": 2.0}}


def pump(server: DvlServer, world, clients: list[socket.socket], parsers: list[wl.Parser],
         until: float) -> list[list[wl.Report]]:
    """Poll the server (advancing sim time as wall time) and read every client until ``until``."""
    got: list[list[wl.Report]] = [[] for _ in clients]
    last = time.monotonic()
    while (now := time.monotonic()) < until:
        world.advance(now - last, np.zeros(2), False)  # sim time follows wall time, as in the simulator
        last = now
        server.poll(world, time.time())
        for i, c in enumerate(clients):
            try:
                data = c.recv(65536)
            except (BlockingIOError, TimeoutError):
                continue
            got[i] += parsers[i].feed(data)
        time.sleep(0.005)  # the loop's tick; not a wait for a condition
    return got


def test_reports_commands_and_refusals_over_tcp():
    world, _ = build_world(parse_scenario(DOC))
    server = DvlServer(SimDvl(Seabed.of(world.grid, 6.0)), port=0)
    a = socket.create_connection(("127.0.0.1", server.port), timeout=5.0)
    b = socket.create_connection(("127.0.0.1", server.port), timeout=5.0)
    for c in (a, b):
        c.setblocking(False)
    pa, pb = wl.Parser(), wl.Parser()
    try:
        a.sendall(b'{"command":"get_config"}\n{"command":"self_destruct"}\nnot json\n'
                  b'{"command":"set_config","parameters":{"range_mode":"deep"}}\n')
        got = pump(server, world, [a, b], [pa, pb], time.monotonic() + 1.5)
        answers = [r for r in got[0] if isinstance(r, wl.Response)]
        assert [(r.response_to, r.success) for r in answers] == [
            ("get_config", True), ("self_destruct", False), ("", False), ("set_config", False)]
        assert answers[0].result is not None and answers[0].result["range_mode"] == "auto"
        assert "unknown command" in answers[1].error_message and "invalid JSON" in answers[2].error_message
        assert "range_mode" in answers[3].error_message and server.device.range_mode == "auto"
        assert not [r for r in got[1] if isinstance(r, wl.Response)]  # answers go to the asker only
        for reports in got:  # both stream: 4 m above the seafloor, range mode 2, 5.5 Hz
            vel = [r for r in reports if isinstance(r, wl.VelocityReport)]
            assert 5 <= len(vel) <= 10  # fewer only when the polling lags
            assert all(r.velocity_valid and r.altitude == 4.0 for r in vel[1:])
            assert any(isinstance(r, wl.DeadReckoningReport) for r in reports)
        assert pa.bad == 0 and pb.bad == 0 and server.counts["bad_commands"] == 3
        a.close()  # one client leaves: the other keeps its stream
        got = pump(server, world, [b], [pb], time.monotonic() + 0.6)
        assert len(server.clients) == 1 and any(isinstance(r, wl.VelocityReport) for r in got[0])
        assert json.loads(wl.encode(wl.get_config())) == {"command": "get_config"}
    finally:
        for c in (a, b):
            c.close()
        server.close()


def closed(c: socket.socket, deadline: float, server: DvlServer, world) -> bool:
    """Whether the server closed ``c`` (EOF or reset) before ``deadline``, polling it meanwhile
    (sim time following wall time, as in :func:`pump`)."""
    last = time.monotonic()
    while (now := time.monotonic()) < deadline:
        world.advance(now - last, np.zeros(2), False)
        last = now
        server.poll(world, time.time())
        try:
            if c.recv(65536) == b"":
                return True
        except BlockingIOError:
            pass
        except OSError:
            return True
        time.sleep(0.005)  # the loop's tick
    return False


def test_a_link_cut_window_closes_connections_and_refuses_new_ones_until_it_ends():
    world, _ = build_world(parse_scenario(DOC))
    t0 = world.state.t
    dev = SimDvl(Seabed.of(world.grid, 6.0), DvlConfig(link_cut=((t0 + 0.3, t0 + 0.9),)))
    server = DvlServer(dev, port=0)
    a = socket.create_connection(("127.0.0.1", server.port), timeout=5.0)
    a.setblocking(False)
    socks = [a]
    try:
        got = pump(server, world, [a], [wl.Parser()], time.monotonic() + 0.25)
        assert any(isinstance(r, wl.VelocityReport) for r in got[0])  # before the cut: it streams
        assert closed(a, time.monotonic() + 2.0, server, world)  # the cut closes it
        assert world.state.t < t0 + 0.9
        b = socket.create_connection(("127.0.0.1", server.port), timeout=5.0)  # during the cut
        b.setblocking(False)
        socks.append(b)
        assert closed(b, time.monotonic() + 2.0, server, world) and world.state.t < t0 + 0.9
        pump(server, world, [], [], time.monotonic() + max(0.0, t0 + 0.95 - world.state.t))
        c = socket.create_connection(("127.0.0.1", server.port), timeout=5.0)  # after it: served again
        c.setblocking(False)
        socks.append(c)
        got = pump(server, world, [c], [wl.Parser()], time.monotonic() + 0.6)
        assert any(isinstance(r, wl.VelocityReport) for r in got[0]) and len(server.clients) == 1
    finally:
        for s in socks:
            s.close()
        server.close()
