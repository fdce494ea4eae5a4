"""protocol.codec.decode under hostile input: for every message class, arbitrary bytes,
msgpack of arbitrary trees, near-valid maps (as msgpack and as JSON) and mangled JSON text.

Invariant: decode either returns a valid message of the asked class, which survives an
encode/decode round trip unchanged, or raises ProtocolError; no other exception escapes.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.codec import decode, encode
from protocol.errors import ProtocolError
from protocol.messages import Goal, MapUpdate, Message
from tests.fuzz.strategies import ALL_MESSAGES, COUNT, near_valid, pack, to_json, trees

FAST = settings(max_examples=100, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
MANY = settings(FAST, max_examples=250)
NEAR = settings(FAST, max_examples=120)


def finite_everywhere(v: Any) -> bool:
    if isinstance(v, float):
        return math.isfinite(v)
    if isinstance(v, (list, tuple)):
        return all(finite_everywhere(x) for x in v)
    if isinstance(v, dict):
        return all(finite_everywhere(x) for x in v.values())
    return True


def check(cls: type[Message], payload: bytes) -> Message | None:
    COUNT["decode"] += 1
    try:
        msg = decode(cls, payload, now=1.7e9)
    except ProtocolError as exc:
        assert str(exc), "a ProtocolError must say what is wrong"
        return None
    assert isinstance(msg, cls)
    d = msg.to_dict()
    assert finite_everywhere({k: v for k, v in d.items() if k not in ("data", "details")})
    assert decode(cls, encode(msg)) == msg
    return msg


@pytest.mark.parametrize("cls", ALL_MESSAGES, ids=lambda c: c.KIND)
@MANY
@given(payload=st.one_of(st.binary(max_size=200),
                         st.binary(max_size=60).map(lambda b: b"{" + b),
                         st.binary(max_size=60).map(lambda b: b"\x80" + b + b"\xc1")))
def test_arbitrary_bytes(cls: type[Message], payload: bytes) -> None:
    check(cls, payload)


@pytest.mark.parametrize("cls", ALL_MESSAGES, ids=lambda c: c.KIND)
@FAST
@given(tree=trees())
def test_msgpack_of_arbitrary_trees(cls: type[Message], tree: Any) -> None:
    check(cls, pack(tree))


@pytest.mark.parametrize("cls", ALL_MESSAGES, ids=lambda c: c.KIND)
@NEAR
@given(data=st.data())
def test_near_valid_maps(cls: type[Message], data: st.DataObject) -> None:
    d = data.draw(near_valid(cls))
    check(cls, pack(d))
    if cls in (Goal, MapUpdate):
        text = to_json(d)
        if text is not None:
            check(cls, text)
            cut = data.draw(st.integers(0, len(text)))
            check(cls, text[:cut])  # truncated
    raw = pack(d)
    check(cls, raw[: data.draw(st.integers(0, len(raw)))])  # truncated msgpack


@pytest.mark.parametrize("cls", (Goal, MapUpdate), ids=lambda c: c.KIND)
@FAST
@given(text=st.one_of(
    st.text(max_size=80).map(lambda s: "{" + s),
    st.sampled_from([
        '{"position": [NaN, 1]}', '{"position": [Infinity, 1]}', '{"position": [-Infinity, 1]}',
        '{"position": [1e999, 1]}', '{"position": [' + "9" * 400 + ', 1]}',
        '{"position": [' + "9" * 5000 + ', 1]}', '{"position": "9,9"}', '{"position": [1]}',
        '{"position": [1, 2, 3, 4]}', '{"add": [[1, 2]], "remove": [[1, 2, 3]]}',
        '{"position": ' + "[" * 5000 + "]" * 5000 + "}", '{"add": ' + "[" * 100000 + "}",
        '{"position": [1, 2], "id": ""}', '{"position": [1, 2], "id": "' + "x" * 1000 + '"}',
        '{"position": [1, 2], "speed": 0}', '{"position": [1, 2], "stamp": -1}',
        '{"position": [true, false]}', '{"position": [1, 2], "schema": 2}', "{}", "{\"\\ud800\": 1}",
        '{"add": []}', '{"add": [[1, 2]], "id": 5}', " \n\t" * 30 + '{"position": [1, 2]}',
    ]),
))
def test_json_text(cls: type[Message], text: str) -> None:
    check(cls, text.encode("utf-8", errors="surrogatepass"))


def test_size_limit_is_checked_before_parsing() -> None:
    big = b'{"position": [1, 2], "pad": "' + b"x" * (8 << 20) + b'"}'
    with pytest.raises(ProtocolError, match="exceeds the limit"):
        decode(Goal, big)
