"""The simulated DVL's TCP side: Water Linked's JSON protocol (protocol.dvl) on a listening port,
as an A50 serves it on 16171. Non-blocking, polled from the simulator's loop thread after each
tick (:meth:`DvlServer.poll`), so the DVL sees the world between ticks and needs no lock.
The device itself is :mod:`sim.dvl`; docs/dvl.md says what it models.
"""

from __future__ import annotations

import logging
import math
import socket
from dataclasses import dataclass, field

import numpy as np

from protocol import dvl as wl
from sim.dvl import DvlInput, SimDvl
from sim.world import World

log = logging.getLogger("sim.dvl")
MAX_CLIENTS = 4
MAX_PENDING = 256 * 1024  # [bytes] unsent output per client; a slower client is dropped
MAX_READ = 65536  # [bytes] per client per poll


@dataclass(slots=True, eq=False)
class _Client:
    sock: socket.socket
    addr: str
    framer: wl.LineFramer = field(default_factory=wl.LineFramer)
    out: bytearray = field(default_factory=bytearray)


class DvlServer:
    """``device`` on TCP ``host:port`` (port 0: any free one, see :attr:`port`)."""

    def __init__(self, device: SimDvl, host: str = "127.0.0.1", port: int = wl.PORT) -> None:
        self.device = device
        self.listener = socket.create_server((host, port), reuse_port=False)
        self.listener.setblocking(False)
        self.port = int(self.listener.getsockname()[1])
        self.clients: list[_Client] = []
        self.counts = {"connections": 0, "dropped": 0, "commands": 0, "bad_commands": 0, "reports": 0}

    def close(self) -> None:
        for c in list(self.clients):
            self._drop(c, "closing")
        self.listener.close()

    def stats(self) -> dict[str, object]:
        d = self.device
        return {"port": self.port, "clients": len(self.clients), **self.counts, "pings": d.pings,
                "locked": d.locked, "altitude": d.altitude, "water_tracking": d.water_tracking}

    # ----------------------------------------------------------------- per tick
    def poll(self, world: World, unix: float) -> None:
        """Accept, read commands, ping when due, send. Never raises for a client's fault."""
        self.serve(sense(world), unix)

    def serve(self, x: DvlInput, unix: float) -> None:
        """:meth:`poll` for a vehicle given as what the DVL measures of it (``x``, at ``x.t`` [s]
        of sim time; ``unix`` [s] the reports' time stamps): any simulator's, e.g. the JSON
        physics' rigid body (sim.json_physics)."""
        t = x.t
        dev = self.device
        cut = dev.link_cut(t)
        if cut:
            for c in list(self.clients):
                self._drop(c, "link cut ([sim] dvl_link_cut)")
        self._accept(refuse=cut)
        for c in list(self.clients):
            self._read(c)
        if dev.due(t):
            self._broadcast(wl.encode(dev.ping(x, int(unix * 1e6))))
            self.counts["reports"] += 1
        if dev.dead_reckoning_due(t):
            self._broadcast(wl.encode(dev.dead_reckoning(t, x.yaw, t)))
        for c in list(self.clients):
            self._flush(c)

    def _accept(self, refuse: bool = False) -> None:
        for _ in range(MAX_CLIENTS):
            try:
                sock, addr = self.listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                log.warning("DVL accept failed: %s", exc)
                return
            sock.setblocking(False)
            if refuse or len(self.clients) >= MAX_CLIENTS:
                sock.close()
                self.counts["dropped"] += 1
                continue
            self.clients.append(_Client(sock, f"{addr[0]}:{addr[1]}"))
            self.counts["connections"] += 1
            log.info("DVL client %s connected", addr)

    def _read(self, c: _Client) -> None:
        try:
            data = c.sock.recv(MAX_READ)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            self._drop(c, str(exc))
            return
        if not data:
            self._drop(c, "closed by the client")
            return
        for line in c.framer.feed(data):
            self.counts["commands"] += 1
            try:
                resp = self.device.handle(wl.parse_command(line))
            except wl.DvlProtocolError as exc:
                self.counts["bad_commands"] += 1
                resp = wl.Response(response_to=_command_name(line), success=False, error_message=str(exc))
            self._queue(c, wl.encode(resp))

    def _broadcast(self, data: bytes) -> None:
        for c in list(self.clients):
            self._queue(c, data)

    def _queue(self, c: _Client, data: bytes) -> None:
        if len(c.out) + len(data) > MAX_PENDING:
            self._drop(c, "not reading")
            return
        c.out += data

    def _flush(self, c: _Client) -> None:
        if not c.out:
            return
        try:
            n = c.sock.send(c.out)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            self._drop(c, str(exc))
            return
        del c.out[:n]

    def _drop(self, c: _Client, why: str) -> None:
        if c in self.clients:
            self.clients.remove(c)
        try:
            c.sock.close()
        except OSError:
            pass
        log.info("DVL client %s gone: %s", c.addr, why)


def _command_name(line: bytes) -> str:
    """The command a malformed line meant, for the response_to of its refusal."""
    try:
        d = wl._load(line)
    except wl.DvlProtocolError:
        return ""
    c = d.get("command")
    return c if isinstance(c, str) and len(c) <= 64 else ""


def sense(world: World) -> DvlInput:
    """What the DVL measures of ``world`` now (3D NED; a 2D vehicle at its constant depth)."""
    p, v = world.ned()
    w = np.zeros(3)
    w[: world.ndim] = world.state.water_velocity
    yaw = world.yaw if math.isfinite(world.yaw) else 0.0
    return DvlInput(world.state.t, np.asarray(p), np.asarray(v), w, yaw)
