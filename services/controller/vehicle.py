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
HEARTBEAT came from, and everything is sent to that address only. Parsing and packing share
pymavlink's MAVLink object (sequence numbers, signing state), so both run under one lock.
"""

from __future__ import annotations

import logging
import math
import select
import threading
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from protocol import mavlink as ml

log = logging.getLogger(__name__)
mav2 = ml.mav2

RECV_TIMEOUT = 0.1  # [s] each blocking receive
HEARTBEAT_PERIOD = 1.0  # [s] our own HEARTBEAT
ACK_TIMEOUT = 0.5  # [s] per attempt
MAX_ATTEMPTS = 5
SLOW_TELEMETRY_HZ = 2.0  # [Hz] SYS_STATUS, VFR_HUD, GLOBAL_POSITION_INT
UDP_MAX = 65535  # [bytes] largest datagram read
MAX_DATAGRAMS = 256  # datagrams read per wake-up before the loop's own work runs again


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


class VehicleLink:
    """MAVLink client of one vehicle over the pymavlink connection string ``url``."""

    def __init__(self, url: str, *, source_system: int = ml.GCS_SYSTEM,
                 source_component: int = ml.GCS_COMPONENT, signing_key: bytes | None = None,
                 telemetry_hz: float = 20.0, link_timeout: float = 3.0,
                 water_density: float = ml.FRESH_WATER) -> None:
        if not (math.isfinite(telemetry_hz) and 0.1 <= telemetry_hz <= 100.0):
            raise ValueError(f"telemetry_hz must lie in [0.1, 100], got {telemetry_hz}")
        if not (math.isfinite(link_timeout) and link_timeout > 0.0):
            raise ValueError(f"link_timeout must be a positive number of seconds, got {link_timeout}")
        self.url = url
        self.telemetry_hz = telemetry_hz
        self.link_timeout = link_timeout
        self.water_density = water_density
        self.signed = signing_key is not None
        self.conn: Any = ml.connect(url, source_system=source_system, source_component=source_component,
                                    signing_key=signing_key)
        self.conn.mav.robust_parsing = True  # bad bytes become BAD_DATA, never an exception
        # udpin: this link owns the socket (see the module docstring)
        self._udp_server = bool(getattr(self.conn, "udp_server", False)) and hasattr(self.conn, "port")
        self.vehicle_address: tuple[str, int] | None = None  # where the vehicle's HEARTBEAT came from
        if self._udp_server:
            self.conn.write = self._udp_write
        self.target_system: int | None = None
        self.target_component: int = ml.VEHICLE_COMPONENT
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self._io_lock = threading.Lock()  # the pymavlink MAVLink object and the socket
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._counts: Counter[str] = Counter()
        self._acks: dict[int, tuple[int, float]] = {}  # command -> (result, monotonic time)
        self._hb_time = -math.inf  # [s] monotonic
        self._hb_count = 0
        self._pos = (0.0, 0.0, 0.0)
        self._vel = (0.0, 0.0, 0.0)
        self._att = (0.0, 0.0, 0.0)
        self._depth: float | None = None
        self._armed = False
        self._mode = "UNKNOWN"
        self._have_position = False
        self._stamp = 0.0
        self._next_heartbeat = 0.0
        self._boot = time.monotonic()

    # ----------------------------------------------------------------- lifecycle
    def start(self) -> None:
        """Start the receive thread."""
        if self._thread is not None:
            return
        self._thread = threading.Thread(target=self._run, name="mavlink-rx", daemon=True)
        self._thread.start()

    def close(self) -> None:
        """Stop the receive thread and close the connection."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        try:
            self.conn.close()
        except OSError as exc:
            log.debug("closing MAVLink connection: %s", exc)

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
                self._send(ml.gcs_heartbeat())
                self._next_heartbeat = now + HEARTBEAT_PERIOD
            try:
                batch = self._receive_udp() if self._udp_server else self._receive_stream()
            except (OSError, ml.MAVError) as exc:
                self._count("receive_errors")
                log.warning("MAVLink receive failed: %s", exc)
                self._stop.wait(RECV_TIMEOUT)
                continue
            for msg, address in batch:
                try:
                    self._handle(msg, address)
                except Exception:  # one bad packet must not end the link: count, log, go on
                    self._count("handler_errors")
                    log.exception("failed to handle %s", msg.get_type())

    def _receive_stream(self) -> list[tuple[ml.Message, tuple[str, int] | None]]:
        """One message of a TCP, serial or udpout link (one peer: no address bookkeeping)."""
        msg = self.conn.recv_match(blocking=True, timeout=RECV_TIMEOUT)
        return [] if msg is None else [(msg, None)]

    def _receive_udp(self) -> list[tuple[ml.Message, tuple[str, int] | None]]:
        """Every message of the datagrams waiting on a udpin socket, each with its sender."""
        sock = self.conn.port
        ready, _, _ = select.select([sock], [], [], RECV_TIMEOUT)
        out: list[tuple[ml.Message, tuple[str, int] | None]] = []
        if not ready:
            return out
        for _ in range(MAX_DATAGRAMS):
            try:
                data, address = sock.recvfrom(UDP_MAX)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:  # an ICMP error of an earlier send: not fatal
                self._count("icmp_errors")
                continue
            self._count("datagrams")
            with self._io_lock:
                mav = self.conn.mav
                mav.buf, mav.buf_index = bytearray(), 0  # a datagram holds whole packets
                mav.expected_length = mav2.HEADER_LEN_V1 + 2
                try:
                    msgs = mav.parse_buffer(data) or []
                except ml.MAVError:
                    self._count("bad_data")
                    continue
                for m in msgs:
                    self.conn.post_message(m)  # pymavlink's bookkeeping (conn.messages, ...)
            out.extend((m, address) for m in msgs)
        return out

    def _udp_write(self, buf: bytes) -> None:
        """``conn.write`` of a udpin link: to the vehicle's address only (called under _io_lock)."""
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
                    self.vehicle_address = address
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
            elif kind == "ATTITUDE":
                att = (float(msg.roll), float(msg.pitch), float(msg.yaw))
                if all(math.isfinite(v) for v in att):
                    self._att = att
            elif kind == "SCALED_PRESSURE2":
                d = ml.depth_from_pressure(float(msg.press_abs), self.water_density)
                if math.isfinite(d):
                    self._depth = d
            elif kind == "COMMAND_ACK":
                self._acks[int(msg.command)] = (int(msg.result), now)
            else:
                return
            self._stamp = time.time()
            self._cond.notify_all()

    # ----------------------------------------------------------------- state
    def state(self) -> VehicleState:
        """A consistent snapshot of the latest telemetry."""
        with self._lock:
            depth = self._depth if self._depth is not None else self._pos[2]
            return VehicleState(stamp=self._stamp, position=self._pos, velocity=self._vel,
                                attitude=self._att, depth=depth, armed=self._armed, mode=self._mode,
                                heartbeat_age=time.monotonic() - self._hb_time,
                                have_position=self._have_position)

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
                if left <= 0.0:
                    return False
                self._cond.wait(min(left, RECV_TIMEOUT))
            return True

    def _wait_for(self, pred: Any, deadline: float) -> bool:
        with self._cond:
            while not pred():
                left = deadline - time.monotonic()
                if left <= 0.0:
                    return False
                self._cond.wait(min(left, RECV_TIMEOUT))
            return True

    # ----------------------------------------------------------------- commands
    def _send(self, msg: ml.Message) -> None:
        with self._io_lock:
            try:
                self.conn.mav.send(msg)
            except OSError as exc:
                self._count("send_errors")
                log.warning("MAVLink send failed: %s", exc)

    def _command(self, build: Any, command: int, deadline: float) -> int | None:
        """Send the COMMAND_LONG ``build(confirmation)`` until acknowledged (at most
        :data:`MAX_ATTEMPTS` times, before ``deadline``); the MAV_RESULT or None."""
        for attempt in range(MAX_ATTEMPTS):
            if time.monotonic() >= deadline or self.target_system is None:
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

    def engage(self, timeout: float = 5.0) -> bool:
        """GUIDED, armed and telemetry requested; True once the HEARTBEAT shows GUIDED+armed."""
        deadline = time.monotonic() + timeout
        if not self.wait_heartbeat(max(0.0, deadline - time.monotonic())):
            log.warning("engage: no vehicle HEARTBEAT")
            return False
        ts, tc = self._ts()
        res = self._command(lambda c: ml.set_mode_command(ts, tc, "GUIDED", confirmation=c),
                            mav2.MAV_CMD_DO_SET_MODE, deadline)
        if res != mav2.MAV_RESULT_ACCEPTED:
            log.warning("engage: GUIDED refused (%s)", "no ack" if res is None else ml.result_name(res))
            return False
        res = self._command(lambda c: ml.arm_command(ts, tc, True, confirmation=c),
                            mav2.MAV_CMD_COMPONENT_ARM_DISARM, deadline)
        if res != mav2.MAV_RESULT_ACCEPTED:
            log.warning("engage: arming refused (%s)", "no ack" if res is None else ml.result_name(res))
            return False
        fast = 1.0 / self.telemetry_hz
        slow = max(fast, 1.0 / SLOW_TELEMETRY_HZ)
        plan = {"LOCAL_POSITION_NED": fast, "ATTITUDE": fast, "SCALED_PRESSURE2": fast,
                "SYS_STATUS": slow, "VFR_HUD": slow, "GLOBAL_POSITION_INT": slow}
        for name, interval in plan.items():
            mid = ml.TELEMETRY[name]
            res = self._command(
                lambda c, m=mid, i=interval: ml.message_interval_command(ts, tc, m, i, confirmation=c),
                mav2.MAV_CMD_SET_MESSAGE_INTERVAL, deadline)
            if res != mav2.MAV_RESULT_ACCEPTED:
                self._count("interval_refused")
                log.warning("engage: %s interval not set (%s)", name,
                            "no ack" if res is None else ml.result_name(res))
        confirmed_after = time.monotonic()
        return self._wait_for(lambda: self._hb_time >= confirmed_after and self._armed
                              and self._mode == "GUIDED", deadline)

    def send_velocity(self, v_ned: Sequence[float]) -> None:
        """Send a velocity setpoint ``v_ned`` [m/s] (north, east, down; a 2-vector means z = 0).
        Raises ValueError for NaN/inf or a wrong length; nothing is sent then."""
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
        self._send(ml.velocity_setpoint(ts, tc, v, time_boot_ms=t_ms))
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
