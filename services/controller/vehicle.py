"""The controller's MAVLink client of the vehicle (docs/ICD.md, "MAVLink"); no Zenoh here.

:class:`VehicleLink` talks to an ArduSub vehicle (or the simulator) the way ArduSub expects:
it waits for the vehicle's HEARTBEAT (``MAV_TYPE_SUBMARINE``), learns the vehicle's system and
component ids from it, sets GUIDED with ``MAV_CMD_DO_SET_MODE``, arms with
``MAV_CMD_COMPONENT_ARM_DISARM``, requests telemetry with ``MAV_CMD_SET_MESSAGE_INTERVAL`` (each
checked by its COMMAND_ACK, retried a bounded number of times), sends its own HEARTBEAT at 1 Hz
and streams velocity setpoints (``SET_POSITION_TARGET_LOCAL_NED``, ``MAV_FRAME_LOCAL_NED``, type
mask 3527). All encoding and decoding is in :mod:`protocol.mavlink`.

A receive thread keeps the latest :class:`VehicleState`; packets from other systems and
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
  new address (a restarted vehicle, :func:`protocol.mavlink.heartbeat_frame`);
* at most :data:`MAX_PER_DATAGRAM` messages of one datagram are parsed (``BAD_DATA`` included;
  the rest is dropped, ``datagrams_cut``), at most :data:`MAX_DATAGRAMS` datagrams and
  :data:`MAX_MESSAGES` messages per wake-up of the receive thread;
* the receive thread alone parses, with pymavlink's ``conn.mav``; every sender packs with its own
  MAVLink object (:func:`protocol.mavlink.sender`: its own sequence numbers, the same signing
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
from collections import Counter, deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from protocol import mavlink as ml
from services.controller import telemetry as tm
from services.controller.tlog import TlogWriter

log = logging.getLogger(__name__)
mav2 = ml.mav2

RECV_TIMEOUT = 0.1  # [s] each blocking receive
HEARTBEAT_PERIOD = 1.0  # [s] our own HEARTBEAT
ACK_TIMEOUT = 0.5  # [s] per attempt
MAX_ATTEMPTS = 5
SLOW_TELEMETRY_HZ = 2.0  # [Hz] SYS_STATUS, VFR_HUD, GLOBAL_POSITION_INT
SERVO_HZ = 10.0  # [Hz] SERVO_OUTPUT_RAW (NavState.motor_pwm)
REASON_WAIT = 0.3  # [s] after a refusing COMMAND_ACK, for the STATUSTEXT that explains it
POSITION_FRESH = 1.0  # [s] a LOCAL_POSITION_NED this recent: the vehicle has a position estimate
UDP_MAX = 65535  # [bytes] largest datagram read
MAX_DATAGRAMS = 64  # datagrams read per wake-up before the loop's own work runs again
MAX_MESSAGES = 256  # messages parsed per wake-up (all its datagrams together)
MAX_PER_DATAGRAM = 64  # messages parsed of one datagram (a 1500-byte datagram holds <= 70 HEARTBEATs)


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


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Latest telemetry of the vehicle."""

    stamp: float  # [s] UNIX time of the last update
    position: tuple[float, float, float]  # NED [m]
    velocity: tuple[float, float, float]  # NED over ground [m/s]
    attitude: tuple[float, float, float]  # roll, pitch, yaw [rad]
    depth: float  # [m], positive down
    armed: bool
    mode: str
    heartbeat_age: float  # [s] since the last vehicle HEARTBEAT (inf before the first)
    have_position: bool
    motor_pwm: tuple[int, ...] | None = None  # SERVO_OUTPUT_RAW [us]
    dvl_water_velocity: tuple[float, float, float] | None = None  # NED [m/s], at most 0.5 s old


class VehicleLink:
    """MAVLink client of one vehicle over the pymavlink connection string ``url``."""

    def __init__(self, url: str, *, source_system: int = ml.COMPANION_SYSTEM,
                 source_component: int = ml.COMPANION_COMPONENT, signing_key: bytes | None = None,
                 telemetry_hz: float = 20.0, link_timeout: float = 3.0,
                 water_density: float = ml.FRESH_WATER, tlog: Path | None = None) -> None:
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
        self.conn: Any = ml.connect(url, source_system=source_system, source_component=source_component,
                                    signing_key=signing_key)
        self.conn.mav.robust_parsing = True  # bad bytes become BAD_DATA, never an exception
        # every send packs with this one, never with the receive thread's parser (conn.mav)
        self._tx = ml.sender(self.conn, source_system=source_system, source_component=source_component)
        # udpin: this link owns the socket (see the module docstring)
        self._udp_server = bool(getattr(self.conn, "udp_server", False)) and hasattr(self.conn, "port")
        self.vehicle_address: tuple[str, int] | None = None  # where the vehicle's HEARTBEAT came from
        if self._udp_server:
            self.conn.write = self._udp_write
        self.target_system: int | None = None
        self.target_component: int = ml.VEHICLE_COMPONENT
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._tx_lock = threading.Lock()  # the senders' MAVLink object; never held while parsing
        self._stop = threading.Event()
        self._closed = False
        self._thread: threading.Thread | None = None
        self._counts: Counter[str] = Counter()
        self._acks: dict[int, tuple[int, float]] = {}  # command -> (result, monotonic time)
        self._hb_time = -math.inf  # [s] monotonic
        self._hb_count = 0
        self._pos = (0.0, 0.0, 0.0)
        self._vel = (0.0, 0.0, 0.0)
        self._att = (0.0, 0.0, 0.0)
        self._have_attitude = False  # an ATTITUDE arrived (body_frd setpoints need its yaw)
        self._depth: float | None = None
        self._pwm: tuple[int, ...] | None = None
        self._dvl: tuple[float, float, float] | None = None
        self._dvl_time = -math.inf  # [s] monotonic, when the last DVL_WATER arrived
        self._armed = False
        self._mode = "UNKNOWN"
        self._have_position = False
        self._stamp = 0.0
        self._next_heartbeat = 0.0
        self._boot = time.monotonic()
        self._pos_time = -math.inf  # [s] monotonic, last LOCAL_POSITION_NED
        self._texts: deque[tuple[float, int, str]] = deque(maxlen=64)  # (monotonic, severity, text)
        self._new_texts: deque[tuple[float, int, str]] = deque(maxlen=256)  # not taken yet
        self._chunks: dict[int, list[str]] = {}  # STATUSTEXT id -> chunks so far
        self._origin: tuple[float, float, float] | None = None  # EKF origin [deg, deg, m]
        self._params: dict[str, float] = {}
        self._guided_accepted: bool | None = None  # the last DO_SET_MODE GUIDED answer
        self.epoch = 0  # +1 each time the vehicle (re)appears: first HEARTBEAT, after a loss, new address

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
            now = time.monotonic()
            if now >= self._next_heartbeat and self.target_system is not None:
                self._send(ml.companion_heartbeat())
                self._next_heartbeat = now + HEARTBEAT_PERIOD
            try:
                batch = self._receive_udp() if self._udp_server else self._receive_stream()
            except (OSError, ml.MAVError) as exc:
                self._count("receive_errors")
                log.warning("MAVLink receive failed: %s", exc)
                self._stop.wait(RECV_TIMEOUT)
                continue
            for msg, address in batch:
                if self.tlog is not None and msg.get_type() != "BAD_DATA":
                    self.tlog.add(ml.packet_bytes(msg))
                try:
                    self._handle(msg, address)
                except Exception:  # one bad packet must not end the link: count, log, go on
                    self._count("handler_errors")
                    log.exception("failed to handle %s", msg.get_type())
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

    def _receive_stream(self) -> list[tuple[ml.Message, tuple[str, int] | None]]:
        """One message of a TCP, serial or udpout link (one peer: no address bookkeeping)."""
        msg = self.conn.recv_match(blocking=True, timeout=RECV_TIMEOUT)
        return [] if msg is None else [(msg, None)]

    def _receive_udp(self) -> list[tuple[ml.Message, tuple[str, int] | None]]:
        """The messages of the datagrams waiting on a udpin socket, each with its sender; a
        bounded amount of work (see the module docstring)."""
        sock = self.conn.port
        ready, _, _ = select.select([sock], [], [], RECV_TIMEOUT)
        out: list[tuple[ml.Message, tuple[str, int] | None]] = []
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
                    frame = ml.heartbeat_frame(data, ts, self.target_component)
                    if frame is None:  # not the vehicle: dropped unparsed
                        counts["foreign_address"] += 1
                        if ml.frame_system(data) not in (None, ts):
                            counts["foreign_system"] += 1
                        continue
                    data = frame  # maybe the vehicle, restarted at a new address: that frame only
                try:
                    msgs, cut = ml.parse_datagram(self.conn.mav, data, min(MAX_PER_DATAGRAM, budget))
                except ml.MAVError:
                    counts["bad_data"] += 1
                    continue
                if cut:
                    counts["datagrams_cut"] += 1
                budget -= len(msgs)
                for m in msgs:  # pymavlink's bookkeeping (conn.messages, ...) of the vehicle's messages
                    if m.get_type() != "BAD_DATA" and ts in (None, m.get_srcSystem()):
                        self.conn.post_message(m)
                out.extend((m, address) for m in msgs)
        finally:
            with self._lock:
                self._counts.update(counts)
        return out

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

    def _handle(self, msg: ml.Message, address: tuple[str, int] | None = None) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", "")).lower()
            self._count("refused_signature" if "signature" in reason else "bad_data")
            return
        src = msg.get_srcSystem()
        now = time.monotonic()
        if self.target_system is None:
            if kind == "HEARTBEAT" and int(msg.type) == mav2.MAV_TYPE_SUBMARINE:
                self.target_system = src
                self.target_component = msg.get_srcComponent()
                log.info("vehicle is system %d component %d%s", src, self.target_component,
                         f" at {address[0]}:{address[1]}" if address else "")
            else:
                self._count("before_vehicle")
                return
        if src != self.target_system:
            self._count("foreign_system")
            return
        with self._cond:
            self._counts["received"] += 1
            if kind == "HEARTBEAT":
                if msg.get_srcComponent() != self.target_component or \
                        int(msg.type) != mav2.MAV_TYPE_SUBMARINE:
                    return
                if address is not None and address != self.vehicle_address:
                    if self.vehicle_address is not None:  # e.g. the vehicle restarted
                        self._counts["address_changes"] += 1
                        log.info("vehicle now at %s:%d", *address)
                        self.epoch += 1
                    self.vehicle_address = address
                if now - self._hb_time > self.link_timeout:  # the first, or back after a loss
                    self.epoch += 1
                hb = ml.parse_heartbeat(msg)
                self._armed, self._mode = hb.armed, hb.mode
                self._hb_time = now
                self._hb_count += 1
            elif kind == "LOCAL_POSITION_NED":
                vals = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
                if not all(math.isfinite(v) for v in vals):
                    self._counts["non_finite"] += 1
                    return
                self._pos = (float(msg.x), float(msg.y), float(msg.z))
                self._vel = (float(msg.vx), float(msg.vy), float(msg.vz))
                self._have_position = True
                self._pos_time = now
            elif kind == "ATTITUDE":
                att = (float(msg.roll), float(msg.pitch), float(msg.yaw))
                if all(math.isfinite(v) for v in att):
                    self._att = att
                    self._have_attitude = True
            elif kind == "SERVO_OUTPUT_RAW":
                pwm = tm.servo_pwm(msg)
                if pwm is not None:
                    self._pwm = pwm
            elif kind == "DEBUG_VECT":
                w = tm.dvl_water_ned(msg, self._att)
                if w is None:
                    return
                self._dvl, self._dvl_time = w, now
            elif kind == "SCALED_PRESSURE2":
                d = ml.depth_from_pressure(float(msg.press_abs), self.water_density)
                if math.isfinite(d):
                    self._depth = d
            elif kind == "COMMAND_ACK":
                to = (int(getattr(msg, "target_system", 0)), int(getattr(msg, "target_component", 0)))
                if to[0] not in (0, self.source_system) or to[1] not in (0, self.source_component):
                    self._counts["acks_for_others"] += 1  # e.g. the ground station's command
                    return
                self._acks[int(msg.command)] = (int(msg.result), now)
            elif kind == "STATUSTEXT":
                self._on_statustext(ml.parse_statustext(msg), now)
            elif kind == "GPS_GLOBAL_ORIGIN":
                origin = ml.parse_gps_global_origin(msg)
                if all(math.isfinite(v) for v in origin) and abs(origin[0]) <= 90 and abs(origin[1]) <= 180:
                    if origin != self._origin:
                        log.info("EKF origin %.7f, %.7f, %.2f m", *origin)
                    self._origin = origin
            elif kind == "PARAM_VALUE":
                value = float(msg.param_value)
                if math.isfinite(value):
                    self._params[ml.param_id(msg.param_id)] = value
            else:
                return
            self._stamp = time.time()
            self._cond.notify_all()

    def _on_statustext(self, st: ml.StatusText, now: float) -> None:
        """Collect a STATUSTEXT (chunks joined by their id); under ``_cond``."""
        if st.chunk_id == 0:
            text = st.text
        else:
            parts = self._chunks.setdefault(st.chunk_id, [])
            parts.append(st.text)
            if not st.last_chunk and len(parts) < 8:
                return
            text = "".join(self._chunks.pop(st.chunk_id))
        if len(self._chunks) > 16:  # chunks whose end never came
            self._chunks.clear()
        text = text.strip()
        if not text:
            return
        entry = (now, st.severity, text)
        self._texts.append(entry)
        self._new_texts.append(entry)
        self._counts["statustext"] += 1

    def take_texts(self) -> list[tuple[float, int, str]]:
        """The STATUSTEXTs of the vehicle since the last call: (monotonic [s], MAV_SEVERITY, text)."""
        with self._lock:
            out = list(self._new_texts)
            self._new_texts.clear()
        return out

    def recent_texts(self) -> list[tuple[float, int, str]]:
        """The last STATUSTEXTs (up to 64), oldest first."""
        with self._lock:
            return list(self._texts)

    def origin(self) -> tuple[float, float, float] | None:
        """The vehicle's EKF origin (latitude, longitude [deg], altitude [m]) once it sent one."""
        with self._lock:
            return self._origin

    def param(self, name: str) -> float | None:
        with self._lock:
            return self._params.get(name)

    def preflight(self) -> dict[str, Any]:
        """What stands between the vehicle and GUIDED flight, for the Status."""
        now = time.monotonic()
        with self._lock:
            origin = self._origin
            gcs_sysid = self._params.get("MAV_GCS_SYSID", self._params.get("SYSID_MYGCS"))
            return {
                "heartbeat": now - self._hb_time <= self.link_timeout,
                "position_valid": now - self._pos_time <= POSITION_FRESH,
                "ekf_origin": None if origin is None else
                {"latitude": origin[0], "longitude": origin[1], "altitude": origin[2]},
                "guided_accepted": self._guided_accepted,
                "armed": self._armed,
                "fs_gcs_enable": self._params.get("FS_GCS_ENABLE"),
                "fs_pilot_input": self._params.get("FS_PILOT_INPUT"),
                "gcs_sysid": gcs_sysid,
                "source": [self.source_system, self.source_component],
            }

    # ----------------------------------------------------------------- state
    def state(self) -> VehicleState:
        """A consistent snapshot of the latest telemetry."""
        with self._lock:
            depth = self._depth if self._depth is not None else self._pos[2]
            return VehicleState(stamp=self._stamp, position=self._pos, velocity=self._vel,
                                attitude=self._att, depth=depth, armed=self._armed, mode=self._mode,
                                heartbeat_age=time.monotonic() - self._hb_time,
                                have_position=self._have_position, motor_pwm=self._pwm,
                                dvl_water_velocity=tm.fresh(self._dvl, self._dvl_time,
                                                            time.monotonic()))

    def stats(self) -> dict[str, int]:
        with self._lock:
            out = dict(self._counts)
        out["heartbeats"] = self._hb_count
        if self.signed:
            out.update({f"signing_{k}": v for k, v in ml.signing_stats(self.conn).items()})
        return out

    def link_ok(self, now: float | None = None) -> bool:
        """True when a vehicle HEARTBEAT arrived within ``link_timeout``; ``now`` monotonic [s]."""
        t = time.monotonic() if now is None else now
        with self._lock:
            return t - self._hb_time <= self.link_timeout

    def wait_heartbeat(self, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] for a vehicle HEARTBEAT newer than the link timeout."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while time.monotonic() - self._hb_time > self.link_timeout:
                left = deadline - time.monotonic()
                if left <= 0.0 or self._stop.is_set():
                    return False
                self._cond.wait(min(left, RECV_TIMEOUT))
            return True

    def _wait_for(self, pred: Any, deadline: float) -> bool:
        with self._cond:
            while not pred():
                left = deadline - time.monotonic()
                if left <= 0.0 or self._stop.is_set():
                    return False
                self._cond.wait(min(left, RECV_TIMEOUT))
            return True

    # ----------------------------------------------------------------- commands
    def _send(self, msg: ml.Message) -> None:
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
                tlog.add(ml.packet_bytes(msg))

    def _command(self, build: Any, command: int, deadline: float) -> int | None:
        """Send the COMMAND_LONG ``build(confirmation)`` until acknowledged (at most
        :data:`MAX_ATTEMPTS` times, before ``deadline``); the MAV_RESULT or None."""
        for attempt in range(MAX_ATTEMPTS):
            if time.monotonic() >= deadline or self.target_system is None or self._stop.is_set():
                return None
            sent = time.monotonic()
            self._send(build(attempt))
            until = min(deadline, sent + ACK_TIMEOUT)
            if self._wait_for(lambda s=sent: self._acks.get(command, (0, -math.inf))[1] >= s, until):
                with self._lock:
                    result = self._acks[command][0]
                if result == mav2.MAV_RESULT_IN_PROGRESS:
                    continue
                return result
            self._count("ack_timeouts")
        return None

    def _ts(self) -> tuple[int, int]:
        assert self.target_system is not None
        return self.target_system, self.target_component

    def _reason(self, since: float, command: int) -> str | None:
        """The autopilot's STATUSTEXT about a refused ``command`` sent at ``since`` (monotonic):
        the most severe text between the command and shortly after its COMMAND_ACK (ArduSub
        sends it just before the ACK); it waits up to :data:`REASON_WAIT` for a late one."""
        with self._lock:
            ack_time = self._acks.get(command, (0, time.monotonic()))[1]
        until = ack_time + REASON_WAIT

        def texts() -> list[tuple[float, int, str]]:
            return [t for t in self._texts if since - 0.05 <= t[0] <= until]

        self._wait_for(lambda: bool(texts()), until)
        with self._lock:
            found = texts()
        if not found:
            return None
        return min(found, key=lambda t: (t[1], -t[0]))[2]  # most severe, then latest

    def _refused(self, step: str, res: int | None, since: float, command: int) -> Engagement:
        reason = self._reason(since, command) if res is not None else None
        result = "no ack" if res is None else ml.result_name(res)
        log.warning("engage: %s refused (%s)%s", step, result, f": {reason}" if reason else "")
        return Engagement(False, step, result, reason)

    def request_telemetry(self, deadline: float) -> int:
        """Ask for the telemetry the controller uses at its rates; how many were refused.

        SERVO_OUTPUT_RAW (NavState.motor_pwm) is optional: a vehicle that refuses it (the
        project's simulator does not stream it) is counted in ``optional_interval_refused``,
        not in the result."""
        ts, tc = self._ts()
        fast = 1.0 / self.telemetry_hz
        slow = max(fast, 1.0 / SLOW_TELEMETRY_HZ)
        plan = {"LOCAL_POSITION_NED": fast, "ATTITUDE": fast, "SCALED_PRESSURE2": fast,
                "SYS_STATUS": slow, "VFR_HUD": slow, "GLOBAL_POSITION_INT": slow,
                "SERVO_OUTPUT_RAW": 1.0 / SERVO_HZ}
        optional = {"SERVO_OUTPUT_RAW"}
        refused = 0
        for name, interval in plan.items():
            mid = ml.TELEMETRY.get(name) or getattr(mav2, f"MAVLINK_MSG_ID_{name}")
            res = self._command(
                lambda c, m=mid, i=interval: ml.message_interval_command(ts, tc, m, i, confirmation=c),
                mav2.MAV_CMD_SET_MESSAGE_INTERVAL, deadline)
            if res != mav2.MAV_RESULT_ACCEPTED:
                why = "no ack" if res is None else ml.result_name(res)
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
        res = self._command(lambda c: ml.set_mode_command(ts, tc, "GUIDED", confirmation=c),
                            mav2.MAV_CMD_DO_SET_MODE, deadline)
        if res is not None:
            with self._lock:
                self._guided_accepted = res == mav2.MAV_RESULT_ACCEPTED
        if res != mav2.MAV_RESULT_ACCEPTED:
            return self._refused("GUIDED", res, sent, mav2.MAV_CMD_DO_SET_MODE)
        if proceed is not None and not proceed():
            return Engagement(False, "arm", "withdrawn", "no longer wanted")
        sent = time.monotonic()
        res = self._command(lambda c: ml.arm_command(ts, tc, True, confirmation=c),
                            mav2.MAV_CMD_COMPONENT_ARM_DISARM, deadline)
        if res != mav2.MAV_RESULT_ACCEPTED:
            return self._refused("arm", res, sent, mav2.MAV_CMD_COMPONENT_ARM_DISARM)
        confirmed_after = time.monotonic()
        ok = self._wait_for(lambda: self._hb_time >= confirmed_after and self._armed
                            and self._mode == "GUIDED", deadline)
        return Engagement(True, "done") if ok else Engagement(False, "confirm", "HEARTBEAT not GUIDED+armed")

    # ----------------------------------------------------------------- preparation
    def request_origin(self) -> None:
        """Ask for GPS_GLOBAL_ORIGIN (MAV_CMD_REQUEST_MESSAGE); the answer lands in :meth:`origin`."""
        ts, tc = self._ts()
        self._send(ml.request_message_command(ts, tc, mav2.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN))

    def set_origin(self, latitude: float, longitude: float, altitude: float) -> None:
        """SET_GPS_GLOBAL_ORIGIN: give a vehicle without an EKF origin this one [deg, deg, m]."""
        ts, _ = self._ts()
        self._send(ml.set_gps_global_origin(ts, latitude, longitude, altitude,
                                            int(time.time() * 1e6)))
        self._count("origin_set")

    def request_params(self, names: Sequence[str]) -> None:
        """PARAM_REQUEST_READ each of ``names`` once, without waiting (see :meth:`param`)."""
        ts, tc = self._ts()
        for n in names:
            self._send(ml.param_request_read(ts, tc, n))

    def send_param(self, name: str, value: float) -> None:
        """PARAM_SET once, without waiting; the PARAM_VALUE answer lands in :meth:`param`."""
        ts, tc = self._ts()
        self._send(ml.param_set(ts, tc, name, value))

    def send_velocity(self, v_ned: Sequence[float], *, heading: float | None = None,
                      frame: str = "local_ned") -> None:
        """Send a velocity setpoint ``v_ned`` [m/s] (north, east, down; a 2-vector means z = 0),
        with a heading target ``heading`` [deg from north] when given, in ``frame``
        (``local_ned``, or ``body_frd`` rotated by the vehicle's last ATTITUDE yaw).
        Raises ValueError for NaN/inf, a wrong length or a body_frd setpoint before any ATTITUDE;
        nothing is sent then."""
        v = tuple(float(x) for x in v_ned)
        if len(v) == 2:
            v = (v[0], v[1], 0.0)
        if len(v) != 3 or not all(math.isfinite(x) for x in v):
            self._count("setpoints_refused")
            raise ValueError(f"velocity setpoint must be 3 finite numbers [m/s], got {v_ned!r}")
        if self.target_system is None:
            self._count("setpoints_unaddressed")
            return
        ts, tc = self._ts()
        t_ms = int((time.monotonic() - self._boot) * 1000)
        yaw = None if heading is None else math.radians(heading)
        try:
            msg = ml.velocity_setpoint(ts, tc, v, time_boot_ms=t_ms, yaw=yaw, frame=frame,
                                       vehicle_yaw=self._att[2] if self._have_attitude else None)
        except ml.MavlinkError as exc:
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
        res = self._command(lambda c: ml.arm_command(ts, tc, False, confirmation=c),
                            mav2.MAV_CMD_COMPONENT_ARM_DISARM, deadline)
        if res != mav2.MAV_RESULT_ACCEPTED:
            return False
        after = time.monotonic()
        return self._wait_for(lambda: self._hb_time >= after and not self._armed, deadline)
