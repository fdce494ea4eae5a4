"""The controller's MAVLink client of the vehicle (docs/ICD.md, "MAVLink"); no Zenoh here.

:class:`VehicleLink` talks to an ArduSub vehicle (or the simulator) the way ArduSub expects:
it waits for the vehicle's HEARTBEAT (``MAV_TYPE_SUBMARINE``), learns the vehicle's system and
component ids from it, sets GUIDED with ``MAV_CMD_DO_SET_MODE``, arms with
``MAV_CMD_COMPONENT_ARM_DISARM``, requests telemetry with ``MAV_CMD_SET_MESSAGE_INTERVAL`` (each
checked by its COMMAND_ACK, retried a bounded number of times), sends its own HEARTBEAT at 1 Hz
and streams velocity setpoints (``SET_POSITION_TARGET_LOCAL_NED``, ``MAV_FRAME_LOCAL_NED``, type
mask 3527). All encoding and decoding is in :mod:`protocol.mavlink`; what the vehicle's messages
mean and when to send (HEARTBEATs, command retries) is the sans-IO
:class:`protocol.vehicle_session.VehicleSession`, which this link feeds and asks, under its lock.

A receive thread keeps the session's latest :class:`VehicleState`; packets from other systems and
unparsable bytes are ignored and counted (:meth:`VehicleLink.stats`). Times in this module are
``time.monotonic()`` [s] except ``VehicleState.stamp`` (UNIX time [s]).

On a ``udpin:`` link the link owns the socket: pymavlink's ``mavudp`` would add every new
sender to a set in the receive thread while a sending thread iterates over it (``RuntimeError:
Set changed size during iteration``) and would send every setpoint to every address that ever
sent a datagram. Here each datagram is read with its source address and parsed on its own
(a garbage datagram cannot swallow the next one), the vehicle's address is the one its
HEARTBEAT came from, and everything is sent to that address only.

Inbound traffic must not slow the setpoints (a companion computer shares its cores with video,
and ArduSub alone sends 100-200 messages/s):

* once the vehicle's address is known, a datagram from any other address is dropped before it is
  parsed (counted in ``foreign_address``, and ``foreign_system`` when its first header names
  another system), unless a scan of its bytes finds a HEARTBEAT header of the vehicle's system
  and component: then that one frame is parsed, and a genuine HEARTBEAT moves the vehicle to the
  new address (a restarted vehicle, :func:`protocol.mavlink.link.heartbeat_frame`);
* at most :data:`MAX_PER_DATAGRAM` messages of one datagram are parsed (``BAD_DATA`` included;
  the rest is dropped, ``datagrams_cut``), at most :data:`MAX_DATAGRAMS` datagrams and
  :data:`MAX_MESSAGES` messages per wake-up of the receive thread;
* the receive thread alone parses: the telemetry with :class:`protocol.mavlink.decode.TelemetryDecoder`,
  everything else with pymavlink's ``conn.mav`` (docs/performance.md); every sender packs with its own
  MAVLink object (:func:`protocol.mavlink.link.sender`: its own sequence numbers, the same signing
  key) under a send lock that is never held while parsing, so a setpoint never waits for the
  receive thread.

With ``tlog`` every packet sent and every message parsed (of any system; not unparsable bytes,
nor the datagrams dropped unparsed) is kept in a ``.tlog`` file (:mod:`services.controller.tlog`),
written by the receive thread, flushed every second and closed by :meth:`VehicleLink.close`.
"""

from __future__ import annotations

import logging
import math
import select
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from protocol import vehicle_session as vs
from protocol.mavlink import ardusub as ml_sub
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import decode as ml_decode
from protocol.mavlink import link as ml_link
from protocol.vehicle_session import VehicleState
from services.controller.tlog import TlogWriter

__all__ = ["Engagement", "VehicleLink", "VehicleState"]

log = logging.getLogger(__name__)
mav2 = ml_link.mav2

RECV_TIMEOUT = 0.1  # [s] each blocking receive
UDP_MAX = 65535  # [bytes] largest datagram read
MAX_DATAGRAMS = 64  # datagrams read per wake-up before the loop's own work runs again
MAX_MESSAGES = 256  # messages parsed per wake-up (all its datagrams together)
MAX_PER_DATAGRAM = 64  # messages parsed of one datagram (a 1500-byte datagram holds <= 70 HEARTBEATs)
_LIGHT_POST = frozenset(ml_decode.FAST_TYPES)  # see VehicleLink._post


@dataclass(frozen=True, slots=True)
class Engagement:
    """The outcome of :meth:`VehicleLink.engage`; true when the vehicle is GUIDED and armed.

    ``step`` is where it stopped (``heartbeat``, ``GUIDED``, ``arm``, ``confirm`` or ``done``),
    ``result`` the MAV_RESULT name of a refusal (``no ack`` when none came) and ``reason`` the
    autopilot's STATUSTEXT that came with the refusal, when there was one."""

    ok: bool
    step: str
    result: str | None = None
    reason: str | None = None

    def __bool__(self) -> bool:
        return self.ok


class VehicleLink:
    """MAVLink client of one vehicle over the pymavlink connection string ``url``."""

    def __init__(self, url: str, *, source_system: int = ml_link.COMPANION_SYSTEM,
                 source_component: int = ml_link.COMPANION_COMPONENT, signing_key: bytes | None = None,
                 telemetry_hz: float = 20.0, link_timeout: float = 3.0,
                 water_density: float = ml_sub.FRESH_WATER, tlog: Path | None = None) -> None:
        if not (math.isfinite(telemetry_hz) and 0.1 <= telemetry_hz <= 100.0):
            raise ValueError(f"telemetry_hz must lie in [0.1, 100], got {telemetry_hz}")
        if not (math.isfinite(link_timeout) and link_timeout > 0.0):
            raise ValueError(f"link_timeout must be a positive number of seconds, got {link_timeout}")
        self.url = url
        self.source_system, self.source_component = source_system, source_component
        self.telemetry_hz = telemetry_hz
        self.link_timeout = link_timeout
        self.water_density = water_density
        self.signed = signing_key is not None
        self.tlog = TlogWriter(tlog) if tlog is not None else None  # OSError: cannot create it
        self.conn: Any = ml_link.connect(url, source_system=source_system, source_component=source_component,
                                    signing_key=signing_key)
        self.conn.mav.robust_parsing = True  # bad bytes become BAD_DATA, never an exception
        self._decoder = ml_decode.TelemetryDecoder(self.conn.mav)  # the receive thread's, with conn.mav
        # every send packs with this one, never with the receive thread's parser (conn.mav)
        self._tx = ml_link.sender(self.conn, source_system=source_system, source_component=source_component)
        # udpin: this link owns the socket (see the module docstring)
        self._udp_server = bool(getattr(self.conn, "udp_server", False)) and hasattr(self.conn, "port")
        if self._udp_server:
            self.conn.write = self._udp_write
        self.session = vs.VehicleSession(source_system=source_system, source_component=source_component,
                                         link_timeout=link_timeout, water_density=water_density)
        self._lock = threading.Lock()  # the session's; never held while sending
        self._cond = threading.Condition(self._lock)
        self._tx_lock = threading.Lock()  # the senders' MAVLink object; never held while parsing
        self._stop = threading.Event()
        self._closed = False
        self._thread: threading.Thread | None = None
        self._counts: Counter[str] = Counter()  # the adapter's own (sockets, sends, tlog)
        self._stamp = 0.0  # [s] UNIX time of the last update of the session's state
        self._boot = time.monotonic()

    # the session's view of the vehicle (each a single read: no lock needed)
    @property
    def target_system(self) -> int | None:
        return self.session.target_system

    @property
    def target_component(self) -> int:
        return self.session.target_component

    @property
    def vehicle_address(self) -> tuple[str, int] | None:
        """Where the vehicle's HEARTBEAT came from (a udpin link sends there only)."""
        address: tuple[str, int] | None = self.session.vehicle_address
        return address

    @property
    def epoch(self) -> int:
        """+1 each time the vehicle (re)appears: first HEARTBEAT, after a loss, new address."""
        return self.session.epoch

    # ----------------------------------------------------------------- lifecycle
    def start(self) -> None:
        """Start the receive thread."""
        if self._thread is not None:
            return
        self._thread = threading.Thread(target=self._run, name="mavlink-rx", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the receive thread and close the connection."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        try:
            self.conn.close()
        except OSError as exc:
            log.debug("closing MAVLink connection: %s", exc)
        if self.tlog is not None:  # the receive thread has ended: this thread owns the file now
            try:
                self.tlog.close()
            except OSError as exc:
                log.warning("closing the tlog %s: %s", self.tlog.path, exc)

    def __enter__(self) -> VehicleLink:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ----------------------------------------------------------------- receive
    def _run(self) -> None:
        while not self._stop.is_set():  # bounded by close(); each receive times out
            self._flush()
            try:
                batch = self._receive_udp() if self._udp_server else self._receive_stream()
            except (OSError, ml_link.MAVError) as exc:
                self._count("receive_errors")
                log.warning("MAVLink receive failed: %s", exc)
                self._stop.wait(RECV_TIMEOUT)
                continue
            if batch:
                self._handle_batch(batch)
            if self.tlog is not None:
                self._write_tlog()

    def _write_tlog(self) -> None:
        assert self.tlog is not None
        try:
            self.tlog.write_pending()
        except OSError as exc:  # e.g. the disk is full: stop logging, keep flying
            self._count("tlog_errors")
            log.error("tlog %s: %s; no longer written", self.tlog.path, exc)
            tlog, self.tlog = self.tlog, None
            try:
                tlog.close()
            except OSError:
                pass

    def _receive_stream(self) -> list[tuple[ml_link.Message, tuple[str, int] | None]]:
        """One message of a TCP, serial or udpout link (one peer: no address bookkeeping)."""
        msg = self.conn.recv_match(blocking=True, timeout=RECV_TIMEOUT)
        return [] if msg is None else [(msg, None)]

    def _receive_udp(self) -> list[tuple[ml_link.Message, tuple[str, int] | None]]:
        """The messages of the datagrams waiting on a udpin socket, each with its sender; a
        bounded amount of work (see the module docstring)."""
        sock = self.conn.port
        ready, _, _ = select.select([sock], [], [], RECV_TIMEOUT)
        out: list[tuple[ml_link.Message, tuple[str, int] | None]] = []
        if not ready:
            return out
        counts: Counter[str] = Counter()  # merged under the lock once per wake-up
        budget = MAX_MESSAGES
        try:
            for _ in range(MAX_DATAGRAMS):
                if budget <= 0:
                    break
                try:
                    data, address = sock.recvfrom(UDP_MAX)
                except (BlockingIOError, InterruptedError):
                    break
                except ConnectionRefusedError:  # an ICMP error of an earlier send: not fatal
                    counts["icmp_errors"] += 1
                    continue
                counts["datagrams"] += 1
                vehicle, ts = self.vehicle_address, self.target_system
                if vehicle is not None and ts is not None and address != vehicle:
                    frame = ml_link.heartbeat_frame(data, ts, self.target_component)
                    if frame is None:  # not the vehicle: dropped unparsed
                        counts["foreign_address"] += 1
                        if ml_link.frame_system(data) not in (None, ts):
                            counts["foreign_system"] += 1
                        continue
                    data = frame  # maybe the vehicle, restarted at a new address: that frame only
                try:
                    msgs, cut = self._decoder.parse(data, min(MAX_PER_DATAGRAM, budget))
                except ml_link.MAVError:
                    counts["bad_data"] += 1
                    continue
                if cut:
                    counts["datagrams_cut"] += 1
                budget -= len(msgs)
                for m in msgs:  # pymavlink's bookkeeping (conn.messages, ...) of the vehicle's messages
                    if m.get_type() != "BAD_DATA" and ts in (None, m.get_srcSystem()):
                        self._post(m)
                    out.append((m, address))
        finally:
            with self._lock:
                self._counts.update(counts)
        return out

    def _post(self, m: ml_link.Message) -> None:
        """pymavlink's bookkeeping of a message (``conn.messages``, ...): all of it
        (``post_message``) but for the telemetry the decoder reads itself, of which only what
        is read here is kept (``conn.messages``, the message's ``_timestamp``; not pymavlink's
        packet-loss counters, which nothing here reads)."""
        kind = m._type
        if kind not in _LIGHT_POST:
            self.conn.post_message(m)
            return
        now = time.time()
        m._posted = True
        m._timestamp = now
        self.conn.timestamp = now
        state = self.conn.sysid_state.get(m._header.srcSystem)
        if state is None:
            self.conn.post_message(m)  # a system's first message: pymavlink makes its record
            return
        ml_link.add_message(state.messages, kind, m)

    def _udp_write(self, buf: bytes) -> None:
        """``conn.write`` of a udpin link: to the vehicle's address only (called under _tx_lock)."""
        address = self.vehicle_address
        if address is None:
            self._count("unaddressed")
            return
        try:
            self.conn.port.sendto(buf, address)
        except OSError as exc:
            self._count("send_errors")
            log.debug("MAVLink send to %s failed: %s", address, exc)

    def _count(self, key: str) -> None:
        with self._lock:
            self._counts[key] += 1

    def _handle_batch(self, batch: list[tuple[ml_link.Message, tuple[str, int] | None]]) -> None:
        """Feed the messages of one wake-up to the session under one hold of its lock (kept in the
        tlog first); a message whose handling fails is counted and logged, the others go on."""
        events: list[vs.Event] = []
        failed: list[tuple[ml_link.Message, Exception]] = []
        tlog = self.tlog
        with self._cond:
            updates = self.session.updates
            now = time.monotonic()
            for msg, address in batch:
                if tlog is not None and msg.get_type() != "BAD_DATA":
                    tlog.add(ml_link.packet_bytes(msg))
                try:
                    events += self.session.handle(msg, now, address)
                except Exception as exc:  # one bad packet must not end the link: count, log, go on
                    self._counts["handler_errors"] += 1
                    failed.append((msg, exc))
            if self.session.updates != updates:
                self._stamp = time.time()
                self._cond.notify_all()
        for msg, exc in failed:
            log.error("failed to handle %s", msg.get_type(), exc_info=exc)
        self._log_events(events)

    def _handle(self, msg: ml_link.Message, address: tuple[str, int] | None = None) -> None:
        """Feed one parsed message to the session; log what a person wants to know."""
        with self._cond:
            updates = self.session.updates
            events = self.session.handle(msg, time.monotonic(), address)
            if self.session.updates != updates:
                self._stamp = time.time()
                self._cond.notify_all()
        self._log_events(events)

    @staticmethod
    def _log_events(events: list[vs.Event]) -> None:
        for ev in events:
            if isinstance(ev, vs.VehicleFound):
                log.info("vehicle is system %d component %d%s", ev.system, ev.component,
                         f" at {ev.address[0]}:{ev.address[1]}" if ev.address else "")
            elif isinstance(ev, vs.VehicleMoved):
                log.info("vehicle now at %s:%d", *ev.address)
            elif isinstance(ev, vs.EkfOrigin):
                log.info("EKF origin %.7f, %.7f, %.2f m", ev.latitude, ev.longitude, ev.altitude)

    def _flush(self) -> None:
        """Send what the session says is due now (HEARTBEAT, command attempts)."""
        with self._lock:
            out = self.session.due(time.monotonic())
        for msg in out:
            self._send(msg)

    def take_texts(self) -> list[tuple[float, int, str]]:
        """The STATUSTEXTs of the vehicle since the last call: (monotonic [s], MAV_SEVERITY, text)."""
        with self._lock:
            return self.session.take_texts()

    def recent_texts(self) -> list[tuple[float, int, str]]:
        """The last STATUSTEXTs (up to 64), oldest first."""
        with self._lock:
            return list(self.session.texts)

    def origin(self) -> tuple[float, float, float] | None:
        """The vehicle's EKF origin (latitude, longitude [deg], altitude [m]) once it sent one."""
        with self._lock:
            return self.session.origin

    def param(self, name: str) -> float | None:
        with self._lock:
            return self.session.params.get(name)

    def preflight(self) -> dict[str, Any]:
        """What stands between the vehicle and GUIDED flight, for the Status."""
        with self._lock:
            return self.session.preflight(time.monotonic())

    # ----------------------------------------------------------------- state
    def state(self) -> VehicleState:
        """A consistent snapshot of the latest telemetry."""
        with self._lock:
            return self.session.state(time.monotonic(), self._stamp)

    def stats(self) -> dict[str, int]:
        with self._lock:
            out = dict(self._counts + self.session.counts)
            out["heartbeats"] = self.session.hb_count
        if self.signed:
            out.update({f"signing_{k}": v for k, v in ml_link.signing_stats(self.conn).items()})
        return out

    def link_ok(self, now: float | None = None) -> bool:
        """True when a vehicle HEARTBEAT arrived within ``link_timeout``; ``now`` monotonic [s]."""
        t = time.monotonic() if now is None else now
        with self._lock:
            return self.session.link_ok(t)

    def wait_heartbeat(self, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] for a vehicle HEARTBEAT newer than the link timeout."""
        return self._wait_for(lambda: self.session.link_ok(time.monotonic()), time.monotonic() + timeout)

    def _wait_for(self, pred: Any, deadline: float) -> bool:
        with self._cond:
            while not pred():
                left = deadline - time.monotonic()
                if left <= 0.0 or self._stop.is_set():
                    return False
                self._cond.wait(min(left, RECV_TIMEOUT))
            return True

    # ----------------------------------------------------------------- commands
    def _send(self, msg: ml_link.Message) -> None:
        with self._tx_lock:
            try:
                self._tx.send(msg)
            except OSError as exc:
                self._count("send_errors")
                log.warning("MAVLink send failed: %s", exc)
                return
            tlog = self.tlog
            # a udpin link drops what it sends before the vehicle's address is known: not sent, not kept
            if tlog is not None and not (self._udp_server and self.vehicle_address is None):
                tlog.add(ml_link.packet_bytes(msg))

    def _command(self, build: Callable[[int], ml_link.Message], command: int, deadline: float) -> int | None:
        """Send the COMMAND_LONG ``build(confirmation)`` until acknowledged (the session's
        attempts and retries, before ``deadline``); the MAV_RESULT or None."""
        with self._lock:
            self.session.begin_command(command, build, deadline)
        for _ in range(10 * vs.MAX_ATTEMPTS + 10):  # each round ends at an attempt's timeout at least
            self._flush()
            with self._cond:
                while not self.session.command_done(command):
                    left = self.session.next_due() - time.monotonic()
                    if self._stop.is_set():
                        self.session.cancel_command(command)
                        return None
                    if left <= 0.0:
                        break
                    self._cond.wait(min(left, RECV_TIMEOUT))
                else:
                    return self.session.command_result(command)
        with self._lock:
            self.session.cancel_command(command)
        return None

    def _ts(self) -> tuple[int, int]:
        assert self.target_system is not None
        return self.target_system, self.target_component

    def _reason(self, since: float, command: int) -> str | None:
        """The autopilot's STATUSTEXT about a refused ``command`` sent at ``since`` (monotonic);
        it waits up to :data:`protocol.vehicle_session.REASON_WAIT` after the ACK for a late one."""
        with self._lock:
            until = self.session.reason_until(command, time.monotonic())
        self._wait_for(lambda: self.session.reason(since, until) is not None, until)
        with self._lock:
            return self.session.reason(since, until)

    def _refused(self, step: str, res: int | None, since: float, command: int) -> Engagement:
        reason = self._reason(since, command) if res is not None else None
        result = "no ack" if res is None else ml_sub.result_name(res)
        log.warning("engage: %s refused (%s)%s", step, result, f": {reason}" if reason else "")
        return Engagement(False, step, result, reason)

    def request_telemetry(self, deadline: float) -> int:
        """Ask for the telemetry the controller uses at its rates; how many were refused.

        SERVO_OUTPUT_RAW (NavState.motor_pwm) is optional: a vehicle that refuses it (the
        project's simulator does not stream it) is counted in ``optional_interval_refused``,
        not in the result."""
        ts, tc = self._ts()
        plan = vs.telemetry_plan(self.telemetry_hz)
        optional = vs.OPTIONAL_TELEMETRY
        refused = 0
        for name, interval in plan.items():
            mid = ml_sub.TELEMETRY.get(name) or getattr(mav2, f"MAVLINK_MSG_ID_{name}")
            res = self._command(
                lambda c, m=mid, i=interval: ml_comp.message_interval_command(ts, tc, m, i, confirmation=c),
                mav2.MAV_CMD_SET_MESSAGE_INTERVAL, deadline)
            if res != mav2.MAV_RESULT_ACCEPTED:
                why = "no ack" if res is None else ml_sub.result_name(res)
                if name in optional:
                    self._count("optional_interval_refused")
                    log.info("optional %s interval not set (%s)", name, why)
                    continue
                refused += 1
                self._count("interval_refused")
                log.warning("%s interval not set (%s)", name, why)
        return refused

    def engage(self, timeout: float = 5.0, proceed: Any = None) -> Engagement:
        """GUIDED, then armed (each checked by its COMMAND_ACK); true once the HEARTBEAT shows
        GUIDED+armed. A refusal carries the autopilot's reason (its STATUSTEXT). ``proceed()``
        (when given) is asked before each step: False stops the engagement there."""
        deadline = time.monotonic() + timeout
        if not self.wait_heartbeat(max(0.0, deadline - time.monotonic())):
            log.warning("engage: no vehicle HEARTBEAT")
            return Engagement(False, "heartbeat", "no heartbeat")
        if proceed is not None and not proceed():
            return Engagement(False, "GUIDED", "withdrawn", "no longer wanted")
        ts, tc = self._ts()
        sent = time.monotonic()
        res = self._command(lambda c: ml_comp.set_mode_command(ts, tc, "GUIDED", confirmation=c),
                            mav2.MAV_CMD_DO_SET_MODE, deadline)
        if res is not None:
            with self._lock:
                self.session.guided_accepted = res == mav2.MAV_RESULT_ACCEPTED
        if res != mav2.MAV_RESULT_ACCEPTED:
            return self._refused("GUIDED", res, sent, mav2.MAV_CMD_DO_SET_MODE)
        if proceed is not None and not proceed():
            return Engagement(False, "arm", "withdrawn", "no longer wanted")
        sent = time.monotonic()
        res = self._command(lambda c: ml_comp.arm_command(ts, tc, True, confirmation=c),
                            mav2.MAV_CMD_COMPONENT_ARM_DISARM, deadline)
        if res != mav2.MAV_RESULT_ACCEPTED:
            return self._refused("arm", res, sent, mav2.MAV_CMD_COMPONENT_ARM_DISARM)
        # a HEARTBEAT since the arm command was sent confirms it: the vehicle sends one at once on
        # arming, often in the datagrams of the ACK itself, which a HEARTBEAT newer than the ACK's
        # handling would miss (then the next one, a second later, confirmed it)
        ok = self._wait_for(lambda: self.session.hb_time >= sent and self.session.armed
                            and self.session.mode == "GUIDED", deadline)
        return Engagement(True, "done") if ok else Engagement(False, "confirm", "HEARTBEAT not GUIDED+armed")

    # ----------------------------------------------------------------- preparation
    def request_origin(self) -> None:
        """Ask for GPS_GLOBAL_ORIGIN (MAV_CMD_REQUEST_MESSAGE); the answer lands in :meth:`origin`."""
        ts, tc = self._ts()
        self._send(ml_comp.request_message_command(ts, tc, mav2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN))

    def set_origin(self, latitude: float, longitude: float, altitude: float) -> None:
        """SET_GPS_GLOBAL_ORIGIN: give a vehicle without an EKF origin this one [deg, deg, m]."""
        ts, _ = self._ts()
        self._send(ml_comp.set_gps_global_origin(ts, latitude, longitude, altitude,
                                            int(time.time() * 1e6)))
        self._count("origin_set")

    def request_params(self, names: Sequence[str]) -> None:
        """PARAM_REQUEST_READ each of ``names`` once, without waiting (see :meth:`param`)."""
        ts, tc = self._ts()
        for n in names:
            self._send(ml_comp.param_request_read(ts, tc, n))

    def send_param(self, name: str, value: float) -> None:
        """PARAM_SET once, without waiting; the PARAM_VALUE answer lands in :meth:`param`."""
        ts, tc = self._ts()
        self._send(ml_comp.param_set(ts, tc, name, value))

    def send_velocity(self, v_ned: Sequence[float], *, heading: float | None = None,
                      frame: str = "local_ned", position: Sequence[float] | None = None) -> None:
        """Send a velocity setpoint ``v_ned`` [m/s] (north, east, down; a 2-vector means z = 0),
        with a heading target ``heading`` [deg from north] when given, in ``frame``
        (``local_ned``, or ``body_frd`` rotated by the vehicle's last ATTITUDE yaw).
        With ``position`` [m] (north, east, down in the local frame of LOCAL_POSITION_NED) it is a
        position + velocity target instead (``local_ned`` only), the velocity its feed-forward.
        Raises ValueError for NaN/inf, a wrong length or a body_frd setpoint before any ATTITUDE;
        nothing is sent then."""
        v = tuple(float(x) for x in v_ned)
        if len(v) == 2:
            v = (v[0], v[1], 0.0)
        if len(v) != 3 or not all(math.isfinite(x) for x in v):
            self._count("setpoints_refused")
            raise ValueError(f"velocity setpoint must be 3 finite numbers [m/s], got {v_ned!r}")
        if position is not None:
            p = tuple(float(x) for x in position)
            if len(p) != 3 or not all(math.isfinite(x) for x in p) or frame != "local_ned":
                self._count("setpoints_refused")
                raise ValueError(f"a position target must be 3 finite numbers [m] in local_ned, got "
                                 f"{position!r} in {frame}")
        if self.target_system is None:
            self._count("setpoints_unaddressed")
            return
        ts, tc = self._ts()
        t_ms = int((time.monotonic() - self._boot) * 1000)
        yaw = None if heading is None else math.radians(heading)
        session = self.session
        try:
            if position is not None:
                msg = ml_comp.position_velocity_setpoint(ts, tc, p, v, time_boot_ms=t_ms, yaw=yaw)
            else:
                msg = ml_comp.velocity_setpoint(ts, tc, v, time_boot_ms=t_ms, yaw=yaw, frame=frame,
                                           vehicle_yaw=session.attitude[2] if session.have_attitude else None)
        except ml_link.MavlinkError as exc:
            self._count("setpoints_refused")
            raise ValueError(str(exc)) from exc
        self._send(msg)
        self._count("setpoints_sent")

    def disarm(self, timeout: float = 3.0) -> bool:
        """Disarm; True once the HEARTBEAT shows the vehicle disarmed."""
        deadline = time.monotonic() + timeout
        if self.target_system is None:
            return False
        ts, tc = self._ts()
        res = self._command(lambda c: ml_comp.arm_command(ts, tc, False, confirmation=c),
                            mav2.MAV_CMD_COMPONENT_ARM_DISARM, deadline)
        if res != mav2.MAV_RESULT_ACCEPTED:
            return False
        after = time.monotonic()
        return self._wait_for(lambda: self.session.hb_time >= after and not self.session.armed, deadline)
