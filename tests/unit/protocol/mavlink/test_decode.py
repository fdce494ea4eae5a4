"""protocol.mavlink.decode: the telemetry decoder gives what pymavlink's parser gives, on frames pymavlink
packed (MAVLink 2 with its trailing zeros trimmed, signed or not, several per datagram, other systems')
and on everything it hands to pymavlink (other messages, bad CRC, cut frames, garbage, bad flags)."""

from __future__ import annotations

from typing import Any

import pytest

from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link
from protocol.mavlink import vehicle as ml_veh
from protocol.mavlink.decode import FAST_TYPES, TelemetryDecoder

mav2 = ml_link.mav2
KEY = bytes(range(32))
VEHICLE, OTHER = ml_link.Codec(1, 1), ml_link.Codec(7, 1)
SIGNED = ml_link.Codec(1, 1, signing_key=KEY)

FAST = {
    "LOCAL_POSITION_NED": ml_veh.local_position_ned(1234, (1.5, -2.25, 3.0), (0.1, -0.2, 0.3)),
    "ATTITUDE": ml_veh.attitude(1234, 0.01, -0.02, 1.25, (0.001, 0.002, -0.003)),
    "SCALED_PRESSURE2": ml_veh.scaled_pressure2(1234, 2.0, temperature_c=-3.5),
    "SERVO_OUTPUT_RAW": ml_veh.servo_output_raw(99_000, [1500, 1600, 1400, 1500, 1100, 1900, 0, 1234]),
    "SYS_STATUS": ml_veh.vehicle_sys_status(0x3F, 0x3E, 0x3D, voltage_v=15.2, battery_pct=87),
    "VFR_HUD": ml_veh.vfr_hud(0.7, 0.9, 271.0, 55.0, -2.5, 0.1),
    "GLOBAL_POSITION_INT": ml_veh.global_position_int(1234, (47.4, 8.5), (10.0, -5.0, 2.0), (0.5, -0.5, 0.0),
                                                      123.4),
    "EKF_STATUS_REPORT": ml_veh.ekf_status_report(0x1A7, 0.1, 0.2, 0.3, 0.4, 0.5),
}
#: every field zero or absent from the trimmed payload past the first: MAVLink 2 cuts trailing zeros
ZEROS = {
    "LOCAL_POSITION_NED": ml_veh.local_position_ned(7, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    "SCALED_PRESSURE2": mav2.MAVLink_scaled_pressure2_message(5, 1013.25, 0.0, 0, 0),
    "SERVO_OUTPUT_RAW": ml_veh.servo_output_raw(3, [1500]),
}


def pymavlink_parse(data: bytes, limit: int = 64, key: bytes | None = None) -> tuple[list[Any], bool, Any]:
    mav = ml_link.Codec(2, 191, signing_key=key).mav
    msgs, cut = ml_link.parse_datagram(mav, data, limit)
    return msgs, cut, mav


def fast_parse(data: bytes, limit: int = 64, key: bytes | None = None
               ) -> tuple[list[Any], bool, Any, TelemetryDecoder]:
    mav = ml_link.Codec(2, 191, signing_key=key).mav
    dec = TelemetryDecoder(mav)
    msgs, cut = dec.parse(data, limit)
    return msgs, cut, mav, dec


def view(m: Any) -> dict[str, Any]:
    """Everything of a parsed message: its attributes in order, its header's."""
    d = dict(vars(m))
    header = d.pop("_header", None)
    return {"type": m.get_type(), "order": list(vars(m)), **d,
            "header": vars(header) if header is not None else None}


def same(data: bytes, limit: int = 64, key: bytes | None = None) -> TelemetryDecoder:
    want, want_cut, want_mav = pymavlink_parse(data, limit, key)
    got, got_cut, got_mav, dec = fast_parse(data, limit, key)
    assert [view(m) for m in got] == [view(m) for m in want]
    assert got_cut == want_cut
    for counter in ("total_packets_received", "total_bytes_received"):
        assert getattr(got_mav, counter) == getattr(want_mav, counter), counter
    signing = [{k: v for k, v in vars(m.signing).items() if k != "allow_unsigned_callback"}
               for m in (got_mav, want_mav)]
    assert signing[0] == signing[1]
    return dec


@pytest.mark.parametrize("name", FAST_TYPES)
def test_each_fast_type_decodes_as_pymavlink_does(name: str) -> None:
    frame = VEHICLE.encode(FAST[name])
    dec = same(frame)
    assert dec.fast == 1 and dec.handed == 0
    (m,) = fast_parse(frame)[0]
    assert m.get_type() == name and m.get_srcSystem() == 1 and m.get_msgbuf() == frame


@pytest.mark.parametrize("name", sorted(ZEROS))
def test_trimmed_payloads_are_padded_back(name: str) -> None:
    frame = VEHICLE.encode(ZEROS[name])
    cls = type(ZEROS[name])
    assert frame[1] < cls.unpacker.size  # the payload was trimmed
    dec = same(frame)
    assert dec.fast == 1


def test_a_longer_payload_than_known_is_cut_as_pymavlink_cuts_it() -> None:
    """A newer dialect's extension fields: pymavlink reads the fields it knows."""
    msg = FAST["ATTITUDE"]
    payload = bytes(msg.pack(VEHICLE.mav))[10:-2] + b"\x01\x02\x03"
    header = bytes([0xFD, len(payload), 0, 0, 9, 1, 1, 30, 0, 0])
    crc = ml_link.mav2.x25crc(header[1:] + payload + bytes([msg.crc_extra])).crc
    frame = header + payload + crc.to_bytes(2, "little")
    assert same(frame).fast == 1


def test_many_frames_other_messages_and_other_systems() -> None:
    text = ml_veh.statustext(4, "hello")
    data = b"".join([VEHICLE.encode(FAST["LOCAL_POSITION_NED"]), OTHER.encode(FAST["ATTITUDE"]),
                     VEHICLE.encode(ml_veh.vehicle_heartbeat("GUIDED", True)), VEHICLE.encode(text),
                     VEHICLE.encode(FAST["SCALED_PRESSURE2"])])
    dec = same(data)
    assert dec.fast == 2 and dec.handed == 1  # the HEARTBEAT's tail went to pymavlink
    msgs = fast_parse(data)[0]
    assert [m.get_type() for m in msgs] == ["LOCAL_POSITION_NED", "ATTITUDE", "HEARTBEAT", "STATUSTEXT",
                                            "SCALED_PRESSURE2"]
    assert msgs[1].get_srcSystem() == 7


def test_bad_crc_truncated_frames_garbage_and_flags_go_to_pymavlink() -> None:
    good = VEHICLE.encode(FAST["LOCAL_POSITION_NED"])
    bad_crc = good[:-1] + bytes([good[-1] ^ 0xFF])
    bad_flags = good[:2] + b"\x02" + good[3:]
    for data in (bad_crc, good + bad_crc + good, good[:-3], good + good[:20], b"\x00\x01garbage" + good,
                 good + b"\xfe\x09", bad_flags, good + bad_flags + good, b"", b"\xfd"):
        same(data)
    assert fast_parse(good + bad_crc + good)[3].fast == 1  # up to the bad frame only


def test_signature_skipped_on_a_link_that_does_not_sign() -> None:
    a, b = SIGNED.encode(FAST["ATTITUDE"]), SIGNED.encode(FAST["LOCAL_POSITION_NED"])
    assert a[2] & 1 and len(a) == 12 + a[1] + 13
    dec = same(a + b + VEHICLE.encode(FAST["VFR_HUD"]))
    assert dec.fast == 3
    got, _cut, mav, _dec = fast_parse(a + b)
    assert mav.signing.sig_count == 2 and [m.get_type() for m in got] == ["ATTITUDE", "LOCAL_POSITION_NED"]


def test_a_signing_link_checks_every_signature_with_pymavlink() -> None:
    signed = ml_link.Codec(1, 1, signing_key=KEY)
    frames = signed.encode(FAST["ATTITUDE"]) + signed.encode(FAST["LOCAL_POSITION_NED"])
    forged = ml_link.Codec(1, 1, signing_key=bytes(32)).encode(FAST["ATTITUDE"])
    for data in (frames, forged, VEHICLE.encode(FAST["ATTITUDE"])):  # good, bad signature, unsigned
        dec = same(data, key=KEY)
        assert dec.fast == 0
    got = fast_parse(forged + VEHICLE.encode(FAST["ATTITUDE"]), key=KEY)[0]
    assert [m.get_type() for m in got] == ["BAD_DATA", "BAD_DATA"]


@pytest.mark.parametrize("limit", [1, 2, 3, 4])
def test_the_limit_and_the_cut_as_parse_datagram(limit: int) -> None:
    data = (VEHICLE.encode(FAST["ATTITUDE"]) * 2 + VEHICLE.encode(ml_comp.companion_heartbeat())
            + VEHICLE.encode(FAST["VFR_HUD"]))
    same(data, limit)


def test_only_scalar_messages_are_decoded_here() -> None:
    with pytest.raises(ValueError, match="array or string"):
        TelemetryDecoder(VEHICLE.mav, ("STATUSTEXT",))
