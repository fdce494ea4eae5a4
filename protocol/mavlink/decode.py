"""A MAVLink 2 decoder of the few messages a vehicle streams many times a second (docs/ICD.md,
"MAVLink"; docs/performance.md, "The controller's receive path").

:class:`TelemetryDecoder` reads whole, valid MAVLink 2 frames of :data:`FAST_TYPES` itself (header,
CRC with pymavlink's ``crc_extra``, payload trimmed of its trailing zeros padded back, a signature
skipped when the link does not sign) and builds the same pymavlink message objects pymavlink's own
parser would; from the first byte that is anything else (another message, MAVLink 1, a bad CRC or
length, incompatibility flags, any frame on a link that signs, garbage) the rest of the datagram
goes to pymavlink's parser (:func:`protocol.mavlink.link.parse_datagram`), so every other case
behaves as before. Pure: bytes in, messages out.
"""

from __future__ import annotations

import operator
import struct
from typing import Any

from protocol.mavlink.link import Message, mav2, parse_datagram

#: The messages decoded here: the controller's 20 Hz and 10 Hz telemetry and the slower ones it asks
#: for (protocol.vehicle_session.telemetry_plan). All scalar fields (no arrays, no strings).
FAST_TYPES = ("LOCAL_POSITION_NED", "ATTITUDE", "SCALED_PRESSURE2", "SERVO_OUTPUT_RAW", "SYS_STATUS",
              "VFR_HUD", "GLOBAL_POSITION_INT", "EKF_STATUS_REPORT")

_STX = 0xFD  # MAVLink 2
_HEADER = 10
_CRC = 2
_SIGNATURE = 13
_IFLAG_SIGNED = 0x01
_CRC16 = struct.Struct("<H")


_MCRF4XX = getattr(mav2, "mcrf4xx", None)  # fastcrc's, when installed (pymavlink's dependency)


def _crc16(buf: bytes) -> int:
    """CRC-16/MCRF4XX, MAVLink's checksum (pymavlink's ``x25crc``; C speed with ``fastcrc``)."""
    if _MCRF4XX is not None:
        return int(_MCRF4XX(buf, 0xFFFF))
    return int(mav2.x25crc(buf).crc)


class TelemetryDecoder:
    """Parses datagrams for the pymavlink ``MAVLink`` object ``mav`` (its signing state and counters):
    :meth:`parse` is :func:`protocol.mavlink.link.parse_datagram` with the frames of ``types`` read here."""

    def __init__(self, mav: Any, types: tuple[str, ...] = FAST_TYPES) -> None:
        self.mav = mav
        self._table: dict[int, tuple[Any, bytes, struct.Struct, Any]] = {}
        for name in types:
            cls = mav2.mavlink_map[getattr(mav2, f"MAVLINK_MSG_ID_{name}")]
            if sum(cls.lengths) != len(cls.lengths) or "char" in cls.fieldtypes or len(cls.orders) < 2:
                raise ValueError(f"{name} has array or string fields (or one field): not decoded here")
            # the payload's values (wire order) in ``fieldnames`` order, as pymavlink's ``orders`` maps them
            self._table[cls.id] = (cls, bytes([cls.crc_extra]), cls.unpacker,
                                   operator.itemgetter(*cls.orders))
        self.fast = 0  # frames decoded here
        self.handed = 0  # datagram tails handed to pymavlink

    def parse(self, data: bytes, limit: int) -> tuple[list[Message], bool]:
        """At most ``limit`` messages of one datagram and True when it held more (not parsed);
        ``BAD_DATA`` entries included, as :func:`protocol.mavlink.link.parse_datagram`."""
        out: list[Message] = []
        n = len(data)
        i = 0
        mav = self.mav
        signing = mav.signing.secret_key is not None
        table = self._table
        while i < n:
            if len(out) >= limit:
                mav.total_bytes_received += n  # pymavlink counts the whole datagram
                return out, True
            if data[i] != _STX or n - i < _HEADER + _CRC:
                break
            mlen, incompat = data[i + 1], data[i + 2]
            if incompat & ~_IFLAG_SIGNED or signing:
                break  # pymavlink refuses the flags, or checks the signature (or its absence)
            entry = table.get(data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16)
            if entry is None:
                break
            body = i + _HEADER + mlen
            end = body + _CRC + (_SIGNATURE if incompat else 0)
            if end > n:
                break
            cls, extra, unpacker, order = entry
            crc = data[body] | data[body + 1] << 8
            if _crc16(bytes(data[i + 1:body]) + extra) != crc:
                break
            payload = bytes(data[i + _HEADER:body])
            size = unpacker.size
            if mlen < size:
                payload += bytes(size - mlen)  # MAVLink 2 trims trailing zero bytes
            msgbuf = bytearray(data[i:end])
            # the object pymavlink's decode builds (``cls(*fields)`` and its _header, _msgbuf, ...),
            # its attributes set at once
            m = cls.__new__(cls)
            d = m.__dict__
            d["_header"] = mav2.MAVLink_header(cls.id, incompat, data[i + 3], mlen, data[i + 4],
                                               data[i + 5], data[i + 6])
            d["_payload"] = msgbuf[6:-(_CRC + (_SIGNATURE if incompat else 0))]
            d["_msgbuf"] = msgbuf
            d["_crc"] = crc
            d["_fieldnames"] = cls.fieldnames
            d["_type"] = cls.msgname
            d["_signed"] = False
            d["_link_id"] = None
            d["_instances"] = None
            d["_instance_field"] = cls.instance_field
            d["_instance_offset"] = cls.instance_offset
            d.update(zip(cls.fieldnames, order(unpacker.unpack(payload[:size])), strict=True))
            if incompat:
                mav.signing.sig_count += 1
            mav.total_packets_received += 1
            out.append(m)
            self.fast += 1
            i = end
        if i >= n:
            mav.total_bytes_received += n
            return out, False
        mav.total_bytes_received += i
        self.handed += 1
        rest, cut = parse_datagram(mav, data[i:], limit - len(out))
        out.extend(rest)
        return out, cut
