"""The DVL client service: a Water Linked DVL (A50/A125) over TCP in, ``Dvl`` on the bus out.

    python -m services.dvl [--host HOST] [--port 16171] [--tracking keep|bottom|water]
                           [--silence S] [--mavlink URL [--no-feed-autopilot]] [zenoh options]

Data flow: one TCP connection to the DVL (``--host``, port 16171); its bytes go through
:class:`protocol.dvl.Parser` (framing, typed reports; bad and truncated lines counted and
dropped); each velocity report becomes a :class:`protocol.messages.Dvl`
(:func:`services.dvl.core.to_message`, with the latest dead-reckoning position) on
``uuv/{v}/dvl``. The link is up with the first bytes of a connection; a closed or silent one
(nothing for ``--silence`` seconds; an A50 reports at 1 Hz or more even without lock) is dropped
and retried with a back-off of 0.2 s doubling to 5 s, for ever: never fatal. Link and
bottom-lock changes are ``dvl`` events (:class:`services.dvl.core.LinkState`). On each
connection the client asks for the device's configuration (``get_config``) and, with
``--tracking bottom|water``, sets its range mode (``auto`` | ``wt``). Status on
``uuv/{v}/status/dvl``; presence on ``uuv/{v}/alive/dvl``.

With ``--mavlink URL`` (a link to the autopilot, owned by this loop's thread) it also feeds
ArduSub's EKF as BlueOS's DVL extension does (:mod:`services.dvl.feed`): per valid bottom-track
report a VISION_POSITION_DELTA and a DISTANCE_SENSOR, as system 1, component 197; it reads the
autopilot's ATTITUDE for the angle deltas, and when another component sends VISION_POSITION_DELTA
(or VISION_SPEED/POSITION_ESTIMATE) it stops feeding for good with one ``error`` ``dvl`` event
(``data.state`` ``other_feeder``). ``--no-feed-autopilot`` ([dvl] feed_autopilot = false) leaves
the autopilot alone.
docs/dvl.md has the protocol and how to connect a real A50.
"""

from __future__ import annotations

import logging
import math
import select
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any

from protocol import dvl as wl
from protocol import keys
from protocol.bus import Bus, BusConfig, open_session
from protocol.errors import ProtocolError
from protocol.mavlink import ardusub as ml_sub
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link
from protocol.messages import Notice, Status
from services.dvl import core
from services.dvl.feed import Feeder

log = logging.getLogger("services.dvl")
SERVICE = "dvl"
DEFAULT_HOST = "192.168.194.95"  # the A50's fallback address (Water Linked, "Networking")
TRACKING = ("keep", "bottom", "water")
READ_SIZE = 65536
POLL = 0.1  # [s] longest wait in the loop (status queries, stop)


@dataclass(frozen=True, slots=True, kw_only=True)
class DvlClientConfig:
    bus: BusConfig
    vehicle: str
    host: str = DEFAULT_HOST
    port: int = wl.PORT
    tracking: str = "keep"  # keep the device's range mode, or set bottom (auto) / water (wt)
    silence: float = 3.0  # [s] without a byte from the DVL: the link is lost
    connect_timeout: float = 2.0  # [s]
    backoff_first: float = 0.2  # [s]
    backoff_most: float = 5.0  # [s]
    mavlink: str | None = None  # the autopilot's link (pymavlink connection string); None: no feed
    feed_autopilot: bool = True  # with a link: VISION_POSITION_DELTA, DISTANCE_SENSOR (services.dvl.feed)
    heading_offset: float = 0.0  # [deg] the autopilot's heading error, taken out of the fed displacements


class DvlClient:
    """The adapter: one Bus, one TCP connection (or none while reconnecting)."""

    def __init__(self, bus: Bus, cfg: DvlClientConfig, autopilot: Any = None) -> None:
        self.bus = bus
        self.cfg = cfg
        self.autopilot = autopilot  # a pymavlink connection, owned by this loop's thread (or None)
        self.feeder = Feeder(ml_link.COMPANION_SYSTEM, ml_comp.DVL_COMPONENT,
                             heading_offset=math.radians(cfg.heading_offset))
        self.t0 = time.monotonic()
        self.next_heartbeat = 0.0
        self.streams_requested = False
        self.mavlink_errors = 0
        self.address = f"{cfg.host}:{cfg.port}"
        self.sock: socket.socket | None = None
        self.parser = wl.Parser()
        self.link = core.LinkState(self.address)
        self.backoff = core.Backoff(cfg.backoff_first, cfg.backoff_most)
        self.next_try = 0.0  # [s] monotonic
        self.last_rx = 0.0  # [s] monotonic
        self.last_report: float | None = None  # [s] UNIX
        self.dead_reckoning: wl.DeadReckoningReport | None = None
        self.last: wl.VelocityReport | None = None
        self.device_config: dict[str, Any] | None = None
        self.published = 0
        self.connections = 0
        self.failed_commands = 0
        self.heard = False

    def status(self) -> Status:
        now = time.time()
        p, last = self.parser, self.last
        age = None if self.last_report is None else now - self.last_report
        return Status(stamp=now, service=SERVICE, state="connected" if self.sock else "connecting",
                      uptime_s=self.bus.uptime(),
                      details={"address": self.address, "connections": self.connections,
                               "link_losses": self.link.losses, "lines": p.lines, "bad_lines": p.bad,
                               "truncated_lines": p.truncated, "last_error": p.last_error,
                               "reports": dict(p.counts), "published": self.published,
                               "last_report_age_s": age,
                               "valid": None if last is None else last.velocity_valid,
                               "tracking": None if last is None else last.tracking_mode,
                               "altitude": None if last is None else last.altitude,
                               "fom": None if last is None else last.fom,
                               "format": None if last is None else last.format,
                               "device_config": self.device_config, "failed_commands": self.failed_commands,
                               "autopilot_feed": None if self.autopilot is None else {
                                   "url": self.cfg.mavlink, "fed": self.feeder.fed,
                                   "skipped": self.feeder.skipped, "refused": self.feeder.refused,
                                   "errors": self.mavlink_errors,
                                   "heading_offset_deg": self.cfg.heading_offset}})

    def _notify(self, n: Notice | None) -> None:
        if n is not None:
            self.bus.event(n.kind, n.message, level=n.level, **n.data)

    # ----------------------------------------------------------------- link
    def connect(self) -> None:
        try:
            sock = socket.create_connection((self.cfg.host, self.cfg.port), timeout=self.cfg.connect_timeout)
        except OSError as exc:
            delay = self.backoff.delay()
            self.next_try = time.monotonic() + delay
            log.debug("DVL %s: %s; next try in %.1f s", self.address, exc, delay)
            return
        sock.setblocking(False)
        self.sock = sock
        self.connections += 1
        self.backoff.reset()
        self.last_rx = time.monotonic()
        self.parser.framer.reset()
        self.heard = False  # the link counts as up with the first bytes from the DVL
        commands = [wl.get_config()]
        if self.cfg.tracking != "keep":
            commands.insert(0, wl.water_tracking(self.cfg.tracking == "water"))
        for c in commands:
            self._send(c)

    def drop(self, why: str) -> None:
        if self.sock is not None:
            try:
                self.sock.close()
            except OSError:
                pass
            self.sock = None
        self.parser.framer.reset()
        self._notify(self.link.on_lost(why))
        self.next_try = time.monotonic() + self.backoff.delay()

    def _send(self, cmd: wl.Command) -> None:
        if self.sock is None:
            return
        try:
            self.sock.sendall(wl.encode(cmd))  # a few dozen bytes: the socket buffer takes them
        except OSError as exc:
            self.drop(f"send failed: {exc}")

    # ----------------------------------------------------------------- input
    def read(self) -> None:
        sock = self.sock
        assert sock is not None
        try:
            ready, _, _ = select.select([sock], [], [], POLL)
        except (OSError, ValueError) as exc:
            self.drop(str(exc))
            return
        if ready:
            try:
                data = sock.recv(READ_SIZE)
            except (BlockingIOError, InterruptedError):
                data = None
            except OSError as exc:
                self.drop(str(exc))
                return
            if data == b"":
                self.drop("closed by the DVL")
                return
            if data:
                self.last_rx = time.monotonic()
                if not self.heard:
                    self.heard = True
                    self._notify(self.link.on_connected())
                for r in self.parser.feed(data):
                    self.handle(r, time.time())
        if time.monotonic() - self.last_rx > self.cfg.silence:
            self.drop(f"nothing received for {self.cfg.silence:g} s")

    def handle(self, r: wl.Report, now: float) -> None:
        if isinstance(r, wl.VelocityReport):
            self.last, self.last_report = r, now
            self._notify(self.link.on_report(r))
            try:
                msg = core.to_message(r, now, self.dead_reckoning)
            except ProtocolError as exc:  # a report the contract cannot carry: counted, dropped
                self.parser.bad += 1
                self.parser.last_error = str(exc)
                return
            self.bus.publish(keys.dvl(self.bus.vehicle), msg)
            self.published += 1
            self.feed(r, now)
        elif isinstance(r, wl.DeadReckoningReport):
            self.dead_reckoning = r
        else:
            if not r.success:
                self.failed_commands += 1
                self.bus.event("warning", f"DVL refused {r.response_to or 'a command'}: {r.error_message}",
                               level="warning", response_to=r.response_to)
            elif r.response_to == "get_config" and r.result is not None:
                self.device_config = r.result

    # ----------------------------------------------------------------- autopilot
    def feed(self, r: wl.VelocityReport, now: float) -> None:
        """VISION_POSITION_DELTA and DISTANCE_SENSOR of a report (services.dvl.feed), when feeding."""
        if self.autopilot is None:
            return
        d = self.feeder.delta(r)
        if d is not None:
            tov = r.time_of_validity if r.time_of_validity is not None else int(now * 1e6)
            self._mav_send(ml_comp.vision_position_delta(tov, d.time_delta_usec, d.angle_delta,
                                                         d.position_delta, d.confidence))
        cm = self.feeder.distance_cm(r)
        if cm is not None:
            self._mav_send(ml_comp.distance_sensor(int((time.monotonic() - self.t0) * 1000), cm))

    def _mav_send(self, msg: Any) -> None:
        try:
            self.autopilot.mav.send(msg)
        except OSError as exc:  # nobody listening yet: the autopilot link is best effort
            self.mavlink_errors += 1
            log.debug("MAVLink send failed: %s", exc)

    def poll_autopilot(self, limit: int = 100) -> None:
        """The autopilot's messages: its attitude (for the angle deltas) and any other feeder."""
        conn = self.autopilot
        if conn is None:
            return
        mono = time.monotonic()
        if mono >= self.next_heartbeat:
            self.next_heartbeat = mono + 1.0
            self._mav_send(ml_comp.companion_heartbeat())
        for _ in range(limit):
            try:
                msg = conn.recv_match(blocking=False, timeout=0.01)  # (timeout 0 would return at once)
            except (OSError, ml_link.MAVError) as exc:
                self.mavlink_errors += 1
                log.warning("MAVLink receive failed: %s", exc)
                return
            if msg is None:
                return
            kind = msg.get_type()
            if kind == "ATTITUDE":
                self.feeder.attitude(msg.roll, msg.pitch, msg.yaw)
            elif kind == "HEARTBEAT" and not self.streams_requested and msg.get_srcComponent() == 1:
                self.streams_requested = True  # ATTITUDE at 10 Hz on this link
                self._mav_send(ml_comp.message_interval_command(msg.get_srcSystem(), 1,
                                                           ml_sub.TELEMETRY["ATTITUDE"], 0.1))
            elif kind in ("VISION_POSITION_DELTA", "VISION_SPEED_ESTIMATE", "VISION_POSITION_ESTIMATE"):
                why = self.feeder.other_feeder(msg.get_srcSystem(), msg.get_srcComponent(), kind)
                if why is not None:
                    self.bus.event("dvl", why, level="error", state="other_feeder",
                                   system=msg.get_srcSystem(), component=msg.get_srcComponent())

    # ----------------------------------------------------------------- loop
    def run(self, stop: threading.Event) -> None:
        while not stop.is_set():
            self.bus.serve()
            self.poll_autopilot()
            if self.sock is None:
                if time.monotonic() >= self.next_try:
                    self.connect()
                else:
                    stop.wait(min(POLL, max(0.0, self.next_try - time.monotonic())))
                continue
            self.read()
        if self.sock is not None:
            self.sock.close()
            self.sock = None


def main(cfg: DvlClientConfig, stop: threading.Event) -> int:
    """Run the client until ``stop`` is set; 0 on a clean shutdown."""
    autopilot = None
    if cfg.mavlink is not None and cfg.feed_autopilot:
        try:
            autopilot = ml_link.connect(cfg.mavlink, source_system=ml_link.COMPANION_SYSTEM,
                                   source_component=ml_comp.DVL_COMPONENT)
        except (OSError, ValueError) as exc:
            log.error("cannot open the autopilot link %s: %s", cfg.mavlink, exc)
            return 2
    try:
        with open_session(cfg.bus) as session:
            bus = Bus(session, cfg.vehicle, SERVICE)
            client = DvlClient(bus, cfg, autopilot)
            bus.set_status(client.status)
            try:
                feed = f"; feeding the autopilot on {cfg.mavlink}" if autopilot is not None else ""
                bus.event("started", f"DVL client for {client.address} (tracking: {cfg.tracking}){feed}")
                client.run(stop)
                bus.event("stopped", "DVL client stopped")
            finally:
                bus.close()
    finally:
        if autopilot is not None:
            autopilot.close()
    return 0
