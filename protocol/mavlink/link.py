"""The MAVLink link (docs/ICD.md, "MAVLink"): ids, connections, datagrams, .tlog records, signing.

Optional MAVLink 2 signing with a 32-byte key (docs/security.md): pymavlink refuses a signed packet whose
48-bit timestamp (10 us units since 2015-01-01) is not newer than the last one of its (link, system,
component) stream. :func:`connect` is the only function here that opens a link; the rest is pure.
"""

from __future__ import annotations

import functools
import math
import re
import struct
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2
from pymavlink.dialects.v20.ardupilotmega import MAVError, MAVLink_message  # noqa: F401 (re-exported)
from pymavlink.mavutil import add_message  # noqa: F401 (re-exported: conn.messages bookkeeping)

# --------------------------------------------------------------------------- ids
DIALECT = "ardupilotmega"
#: A pymavlink MAVLink_message; its fields are dynamic attributes, so typed loosely.
Message = Any
VEHICLE_SYSTEM = 1
VEHICLE_COMPONENT = mav2.MAV_COMP_ID_AUTOPILOT1  # 1
GCS_SYSTEM = 255
GCS_COMPONENT = mav2.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
#: The controller's default ids: the vehicle's system id with the companion computer's component
#: (never the ground station's 255, whose HEARTBEAT ArduSub's GCS failsafe watches).
COMPANION_SYSTEM = 1
COMPANION_COMPONENT = mav2.MAV_COMP_ID_ONBOARD_COMPUTER  # 191
SIGNING_KEY_LEN = 32  # [bytes]
_SIGNING_EPOCH = 1420070400  # [s] 2015-01-01, MAVLink signing timestamps start here


class MavlinkError(ValueError):
    """A MAVLink message that does not satisfy the contract (wrong frame, mask, NaN, ...)."""


def finite3(name: str, v: Sequence[float]) -> tuple[float, float, float]:
    if len(v) != 3:
        raise MavlinkError(f"{name} needs 3 components (north, east, down), got {len(v)}")
    out = (float(v[0]), float(v[1]), float(v[2]))
    if not all(math.isfinite(c) for c in out):
        raise MavlinkError(f"{name} must be finite, got {out}")
    return out


# --------------------------------------------------------------------------- connections


def connect(url: str, *, source_system: int, source_component: int,
            signing_key: bytes | None = None,
            allow_unsigned: Iterable[int] = ()) -> Any:
    """Open a pymavlink connection (``udpin:HOST:PORT``, ``udpout:HOST:PORT``, ``tcp:...``, a
    serial device, ...) speaking MAVLink 2 / ardupilotmega with the given ids.

    With ``signing_key`` every outgoing packet is signed and incoming packets must be signed
    with the same key, except the message ids in ``allow_unsigned``. A ``udpin`` connection
    cannot send before it has received (it learns its peer's address from the first packet).
    """
    conn = mavutil.mavlink_connection(url, source_system=source_system,
                                      source_component=source_component, dialect=DIALECT,
                                      autoreconnect=True)
    if signing_key is not None:
        setup_signing(conn, signing_key, allow_unsigned=allow_unsigned)
    return conn


def sender(conn: Any, *, source_system: int, source_component: int) -> Any:
    """A pymavlink ``MAVLink`` object that packs messages and writes them to ``conn`` and does
    nothing else: its own sequence numbers and, when ``conn`` signs, its own signing state (the
    key, link id and timestamp of ``conn.mav``, taken now). ``conn.mav`` is then the receiving
    thread's parser alone, so a sending thread never waits for a parse."""
    tx = mav2.MAVLink(conn, srcSystem=source_system, srcComponent=source_component)
    rx = conn.mav.signing
    if rx.secret_key is not None and rx.sign_outgoing:
        tx.signing.secret_key = rx.secret_key
        tx.signing.sign_outgoing = True
        tx.signing.link_id = rx.link_id
        tx.signing.timestamp = rx.timestamp
    return tx


# --------------------------------------------------------------------------- datagrams
#: Header bytes of a HEARTBEAT (payload 9 bytes, message id 0): MAVLink 2 ``FD 09 incompat compat seq
#: sys comp 00 00 00`` (incompat 1: signed, 13 more bytes), MAVLink 1 ``FE 09 seq sys comp 00``.
_V2_HEADER, _V1_HEADER, _SIGNATURE = 10, 6, 13
_HEARTBEAT_PAYLOAD = 9


@functools.lru_cache(maxsize=16)
def _heartbeat_patterns(system: int, component: int) -> tuple[re.Pattern[bytes], re.Pattern[bytes]]:
    """MAVLink 2 and MAVLink 1 HEARTBEAT headers of ``system`` / ``component``, each matched from
    its literal ids onwards (the regular-expression engine then scans for them at C speed) and
    checked backwards to the frame's start; the match starts 5 (v2) or 3 (v1) bytes into it."""
    ids = re.escape(bytes([system & 0xFF, component & 0xFF]))
    v2 = re.compile(ids + rb"\x00\x00\x00(?<=\xfd\x09[\x00\x01].." + ids + rb"\x00\x00\x00)", re.S)
    v1 = re.compile(ids + rb"\x00(?<=\xfe\x09." + ids + rb"\x00)", re.S)
    return v2, v1


def heartbeat_frame(data: bytes, system: int, component: int) -> bytes | None:
    """The bytes of the first frame in ``data`` whose header is a HEARTBEAT of ``system`` /
    ``component`` (its signature included), found without parsing: two regular-expression
    scans of ``data`` (about 0.1 ms for 63 kB of other systems' HEARTBEATs); None when there is
    none. Whether it is one (CRC, signature, type) is for the parser to say."""
    v2, v1 = _heartbeat_patterns(system, component)
    starts = []
    if (m := v2.search(data)) is not None:
        starts.append(m.start() - 5)
    if (m := v1.search(data)) is not None:
        starts.append(m.start() - 3)
    if not starts:
        return None
    i = min(starts)
    if data[i] == 0xFD:
        n = _V2_HEADER + _HEARTBEAT_PAYLOAD + 2 + (_SIGNATURE if data[i + 2] & 1 else 0)
    else:
        n = _V1_HEADER + _HEARTBEAT_PAYLOAD + 2
    return bytes(data[i:i + n])


def frame_system(data: bytes) -> int | None:
    """The system id in the header of the frame ``data`` starts with (None: no MAVLink frame)."""
    if len(data) >= _V2_HEADER and data[0] == 0xFD:
        return data[5]
    if len(data) >= _V1_HEADER and data[0] == 0xFE:
        return data[3]
    return None


def parse_datagram(mav: Any, data: bytes, limit: int) -> tuple[list[Message], bool]:
    """At most ``limit`` messages of one datagram (which holds whole frames: the parser ``mav``
    starts afresh), ``BAD_DATA`` entries included, and True when the datagram held more (not
    parsed). With ``mav.robust_parsing`` bad bytes become ``BAD_DATA``; MAVError otherwise."""
    mav.buf, mav.buf_index = bytearray(), 0
    mav.expected_length = mav2.HEADER_LEN_V1 + 2
    out: list[Message] = []
    m = mav.parse_char(data)
    while m is not None:
        out.append(m)
        if len(out) >= limit:
            return out, mav.buf_len() > 0
        m = mav.parse_char(b"")
    return out, False


# --------------------------------------------------------------------------- telemetry logs
#: A .tlog record: the time the packet was sent or received, big-endian uint64 microseconds since
#: the UNIX epoch, then the MAVLink packet as on the wire (what MAVProxy and QGroundControl write
#: and ``mavutil.mavlink_connection(FILE.tlog)`` reads).
_TLOG_STAMP = struct.Struct(">Q")


def tlog_record(usec: int, packet: bytes) -> bytes:
    """One .tlog record of ``packet`` (a whole MAVLink packet) at ``usec`` [us since the epoch]."""
    if not 0 <= usec < 1 << 64:
        raise ValueError(f"tlog time must be microseconds since the UNIX epoch, got {usec}")
    return _TLOG_STAMP.pack(usec) + bytes(packet)


def packet_bytes(msg: Message) -> bytes:
    """The wire bytes of a packed or parsed message (signature included when signed)."""
    return bytes(msg.get_msgbuf())


# --------------------------------------------------------------------------- signing


def load_signing_key(path: str | Path) -> bytes:
    """The 32-byte signing key in ``path``: 32 raw bytes, or 64 hexadecimal characters."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise MavlinkError(f"cannot read signing key file {p}: {exc.strerror}") from exc
    if len(data) == SIGNING_KEY_LEN:
        return data
    text = data.strip()
    if len(text) == 2 * SIGNING_KEY_LEN:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError) as exc:
            raise MavlinkError(f"signing key file {p}: 64 characters but not hexadecimal") from exc
    raise MavlinkError(
        f"signing key file {p} must hold {SIGNING_KEY_LEN} raw bytes or {2 * SIGNING_KEY_LEN} hex "
        f"characters, got {len(data)} bytes (make one with: head -c 32 /dev/urandom > key)"
    )


def signing_timestamp(unix_time: float) -> int:
    """MAVLink signing timestamp for ``unix_time`` [s]: 10 us units since 2015-01-01."""
    return int(max(0.0, unix_time - _SIGNING_EPOCH) * 100_000)


def setup_signing(conn: Any, key: bytes, sign_outgoing: bool = True, *,
                  allow_unsigned: Iterable[int] = (), unix_time: float | None = None) -> None:
    """Enable MAVLink 2 signing on ``conn`` (pymavlink ``setup_signing``).

    Incoming unsigned packets are refused except the ids in ``allow_unsigned``; refused and
    badly signed ones surface as ``BAD_DATA`` and are counted in ``conn.mav.signing``
    (see :func:`signing_stats`). The outgoing timestamp starts at ``unix_time`` (default: now).
    """
    if not isinstance(key, (bytes, bytearray)) or len(key) != SIGNING_KEY_LEN:
        raise MavlinkError(f"a signing key has {SIGNING_KEY_LEN} bytes")
    allowed = frozenset(allow_unsigned)

    def allow(_mav: Any, msg_id: int) -> bool:
        return msg_id in allowed

    initial = None if unix_time is None else signing_timestamp(unix_time)
    conn.setup_signing(bytes(key), sign_outgoing=sign_outgoing, allow_unsigned_callback=allow,
                       initial_timestamp=initial)
    strict_signature_check(conn.mav)


def strict_signature_check(mav: Any) -> None:
    """Make ``mav`` (a pymavlink ``MAVLink`` object) verify a packet's signature BEFORE it
    records the packet's timestamp for its (link, system, component) stream.

    pymavlink 2.4.50 records the timestamp first, so one forged packet with the controller's ids
    and a future timestamp would make every genuine packet of that stream look like a replay
    (a lock-out). The order here is the MAVLink C library's: signature, then the replay check
    (timestamp strictly increasing per stream; a new stream at most one minute behind ours),
    then the stream's timestamp is advanced.
    """
    import hashlib
    import types

    def check_signature(self: Any, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        key = self.signing.secret_key
        if key is None:
            return False
        h = hashlib.sha256()
        h.update(key)
        h.update(msgbuf[:-6])
        if h.digest()[:6] != bytes(msgbuf[-6:]):
            return False
        tlow, thigh = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
        timestamp = tlow + (thigh << 32)
        stream = (msgbuf[-13], src_system, src_component)
        last = self.signing.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            return False  # a replay, or an older packet
        if last is None and timestamp + 6000 * 1000 < self.signing.timestamp:
            return False  # a new stream more than a minute behind us
        self.signing.stream_timestamps[stream] = timestamp
        self.signing.timestamp = max(self.signing.timestamp, timestamp)
        return True

    mav.check_signature = types.MethodType(check_signature, mav)


def signing_stats(conn: Any) -> dict[str, int]:
    """Counters of the signing layer: good/bad signatures, unsigned accepted/refused."""
    s = conn.mav.signing
    return {"signed": int(s.sig_count), "good_signature": int(s.goodsig_count),
            "bad_signature": int(s.badsig_count), "unsigned_accepted": int(s.unsigned_count),
            "refused": int(s.reject_count)}


# --------------------------------------------------------------------------- bytes


class Codec:
    """Bytes <-> messages without a link, as one endpoint (system, component).

    ``encode`` packs (and signs, with a key) one message; ``decode`` returns every message in
    a byte string, ``BAD_DATA`` entries included.
    """

    def __init__(self, system: int, component: int, *, signing_key: bytes | None = None,
                 unix_time: float = _SIGNING_EPOCH + 1.0,
                 allow_unsigned: Callable[[Any, int], bool] | None = None) -> None:
        self.mav = mav2.MAVLink(None, srcSystem=system, srcComponent=component)
        self.mav.robust_parsing = True
        if signing_key is not None:
            self.mav.signing.secret_key = bytes(signing_key)
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = signing_timestamp(unix_time)
            self.mav.signing.allow_unsigned_callback = allow_unsigned or (lambda _m, _i: False)
            strict_signature_check(self.mav)

    def encode(self, msg: Message) -> bytes:
        return bytes(msg.pack(self.mav))

    def decode(self, data: bytes) -> list[Message]:
        return list(self.mav.parse_buffer(data) or [])
