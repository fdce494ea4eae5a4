"""CurrentField (docs/ICD.md, "CurrentField"): the wire form round-trips, and every bad field is refused
naming the field: shape against the data, finite values, bounded speed, the size limit."""

from __future__ import annotations

import base64
import math

import msgpack
import numpy as np
import pytest

from protocol.codec import MAX_PAYLOAD, decode, encode
from protocol.errors import ProtocolError
from protocol.messages import FIELD_MAX_PAYLOAD, MAX_FIELD_SPEED, MAX_FIELD_VALUES, CurrentField


def field(values=None, **kw) -> CurrentField:
    v = np.zeros((4, 3, 2)) if values is None else values
    args = {"stamp": 1.0, "id": "f", "origin": (0.0,) * (v.ndim - 1), "spacing": (2.0,) * (v.ndim - 1)}
    return CurrentField.from_array(v, **{**args, **kw})


def test_round_trip_keeps_the_float32_values_shape_and_placement():
    v = np.random.default_rng(0).normal(0.0, 0.3, (5, 4, 3, 3))
    f = field(v, id="hycom-1", origin=(-10.0, 5.0, 0.0), spacing=(100.0, 50.0, 2.0), valid_until=7.0,
              source="model")
    back = decode(CurrentField, encode(f), max_bytes=FIELD_MAX_PAYLOAD)
    assert back == f and back.shape == (5, 4, 3) and back.spacing == (100.0, 50.0, 2.0)
    assert np.array_equal(back.values(), v.astype(np.float32))
    assert back.values().flags.writeable is False
    raw = msgpack.unpackb(encode(f))
    assert isinstance(raw["data"], bytes) and len(raw["data"]) == 4 * v.size  # float32 msgpack bytes


def test_base64_text_of_a_json_recording_reads_back():
    f = field(np.ones((2, 2, 2)) * 0.25)
    d = {**f.to_dict(), "data": base64.b64encode(f.data).decode()}
    assert CurrentField.from_dict(d) == f
    with pytest.raises(ProtocolError, match="field 'data': text is not base64"):
        CurrentField.from_dict({**d, "data": "not base64!"})


@pytest.mark.parametrize("change, needle", [
    ({"shape": [4]}, "field 'shape': expected 2 or 3"),
    ({"shape": [4, 1]}, "field 'shape': every axis needs an integer of at least 2"),
    ({"shape": [4, 3.0]}, "field 'shape'"),
    ({"shape": [4, 4]}, "field 'data': expected 128 bytes"),  # the data holds 4 x 3 nodes
    ({"origin": [0.0, 0.0, 0.0]}, "field 'origin': expected 2 coordinates"),
    ({"spacing": [1.0, 0.0]}, "field 'spacing': node spacings must be > 0"),
    ({"spacing": [1.0, math.inf]}, r"field 'spacing\[1\]': must be a finite number"),
    ({"data": [0.0] * 24}, "field 'data': expected bytes"),
    ({"valid_until": -1.0}, "field 'valid_until'"),
    ({"id": ""}, "field 'id'"),
])
def test_bad_fields_are_refused_naming_the_field(change, needle):
    d = {**field().to_dict(), **change}
    with pytest.raises(ProtocolError, match=needle):
        CurrentField.from_dict(d)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_values_are_refused(bad):
    v = np.zeros((4, 3, 2))
    v[2, 1, 0] = bad
    d = field().to_dict()
    d["data"] = v.astype("<f4").tobytes()
    with pytest.raises(ProtocolError, match=r"non-finite value .* at node \[2, 1\]"):
        CurrentField.from_dict(d)


def test_speed_is_bounded():
    v = np.zeros((4, 3, 2))
    v[1, 1] = (MAX_FIELD_SPEED * 0.8, MAX_FIELD_SPEED * 0.7)  # each component below, the speed above
    with pytest.raises(ProtocolError, match="exceeds the limit of 10 m/s"):
        field(v)
    v[1, 1] = (MAX_FIELD_SPEED * 0.99, 0.0)
    assert field(v).values()[1, 1, 0] == np.float32(MAX_FIELD_SPEED * 0.99)


def test_size_limit_in_values_and_in_bytes():
    n = int(math.isqrt(MAX_FIELD_VALUES // 2)) + 1  # n x n nodes x 2 components > the limit
    with pytest.raises(ProtocolError, match=f"exceed the limit of {MAX_FIELD_VALUES}"):
        CurrentField(stamp=1.0, id="big", shape=(n, n), origin=(0.0, 0.0), spacing=(1.0, 1.0), data=b"")
    f = field(np.zeros((400, 400, 2)))  # 1.28 MB: over the 1 MiB default input limit, within the field's
    payload = encode(f)
    assert MAX_PAYLOAD < len(payload) < FIELD_MAX_PAYLOAD
    with pytest.raises(ProtocolError, match="exceeds the limit"):
        decode(CurrentField, payload)
    assert decode(CurrentField, payload, max_bytes=FIELD_MAX_PAYLOAD) == f
