"""The wire contract: keys, validation, msgpack/JSON decoding (literal payloads)."""

from __future__ import annotations

import json
import math

import msgpack
import pytest

from protocol import keys
from protocol.codec import decode, decode_dict, encode
from protocol.errors import ProtocolError
from protocol.messages import (
    CurrentEstimate,
    Event,
    Goal,
    MapUpdate,
    NavState,
    Origin,
    Plan,
    Setpoint,
    Status,
    Truth,
    unknown_fields,
)


def test_keys_follow_the_icd():
    assert keys.goal("uuv1") == "uuv/uuv1/goal"
    assert keys.map_update("uuv1") == "uuv/uuv1/map"
    assert keys.plan("a") == "uuv/a/plan"
    assert keys.nav("a") == "uuv/a/nav"
    assert keys.current("a") == "uuv/a/current"
    assert keys.setpoint("a") == "uuv/a/setpoint"
    assert keys.event("a") == "uuv/a/event"
    assert keys.truth("a") == "uuv/a/sim/truth"
    assert keys.status("a", "planner") == "uuv/a/status/planner"
    assert keys.alive("a", "estimator") == "uuv/a/alive/estimator"
    assert keys.origin("a") == "uuv/a/origin"


@pytest.mark.parametrize("bad", ["", "a/b", "*", "uuv 1", "x" * 65, "$"])
def test_vehicle_id_must_be_one_segment(bad):
    with pytest.raises(ProtocolError, match="one key segment"):
        keys.goal(bad)


def test_goal_from_json_gets_stamp_and_defaults():
    g = decode(Goal, b'  {"position": [9, 9]}', now=12.5)
    assert g == Goal(stamp=12.5, position=(9.0, 9.0))
    assert g.id is None and g.speed is None


def test_goal_json_whatever_the_encoding_and_msgpack_round_trip():
    g = Goal(stamp=1.0, position=(1.0, 2.0, 3.0), id="a", speed=0.5)
    assert decode(Goal, encode(g)) == g
    assert decode(Goal, json.dumps(g.to_dict()).encode()) == g


@pytest.mark.parametrize(
    ("payload", "needle"),
    [
        (b'{"position": "9,9"}', "field 'position': expected a list"),
        (b'{"position": [NaN, 1]}', "NaN"),
        (b'{"position": [Infinity, 1]}', "Infinity"),
        (b'{"position": [1]}', "expected 2 or 3 coordinates, got 1"),
        (b'{"position": [1, 2, 3, 4]}', "got 4"),
        (b'{"speed": 1}', "needs field(s) 'position'"),
        (b'{"position": [1, 2], "speed": -1}', "field 'speed'"),
        (b'{"position": [1, 2], "id": 7}', "field 'id'"),
        (b'{"position": [1, true]}', "field 'position[1]'"),
        (b'{"position": [1, 2]', "invalid JSON"),
        (b"[1, 2]", "not a valid msgpack map"),
        (b"", "empty payload"),
        (b"\xc1\xc1", "not a valid msgpack"),
        (msgpack.packb([1, 2]), "must be a map"),
        (msgpack.packb({1: 2}), "not a valid msgpack"),
        (msgpack.packb({"position": [1, 2], "schema": 9}), "schema"),
    ],
)
def test_bad_goals_are_refused_with_a_clear_message(payload, needle):
    with pytest.raises(ProtocolError) as exc:
        decode(Goal, payload, now=1.0)
    assert needle in str(exc.value)


def test_payload_size_limit():
    big = b'{"position": [1, 2], "pad": "' + b"x" * (2 << 20) + b'"}'
    with pytest.raises(ProtocolError, match="exceeds the limit"):
        decode(Goal, big, now=1.0)


def test_unknown_fields_are_ignored_but_listed():
    d = decode_dict(b'{"position": [1, 2], "colour": "red"}', allow_json=True)
    assert unknown_fields(Goal, d) == ["colour"]
    assert decode(Goal, b'{"position": [1, 2], "colour": "red"}', now=1.0).position == (1.0, 2.0)


def test_only_people_messages_accept_json():
    with pytest.raises(ProtocolError):
        decode(NavState, b'{"stamp": 1, "position": [0, 0], "velocity": [0, 0]}')


def test_map_update_needs_changes():
    with pytest.raises(ProtocolError, match="non-empty"):
        decode(MapUpdate, b'{"add": []}', now=1.0)
    u = decode(MapUpdate, b'{"add": [[1, 2]], "remove": [[3, 4]]}', now=1.0)
    assert u.add == ((1.0, 2.0),) and u.remove == ((3.0, 4.0),)


def test_every_message_round_trips():
    msgs = [
        Plan(stamp=1.0, goal_id="g", waypoints=((0.0, 0.0), (1.0, 1.0)), length=math.sqrt(2),
             method="field", speed=1.0, seq=2, reason="deviation"),
        NavState(stamp=1.0, position=(1.0, 2.0, 3.0), velocity=(0.1, 0.2, 0.3), armed=True,
                 mode="GUIDED", commanded=(1.0, 0.0, 0.0)),
        CurrentEstimate(stamp=1.0, velocity=(0.5, -0.5), sigma=(0.01, 0.02), samples=3),
        Setpoint(stamp=1.0, goal_id=None, v_desired=(1.0, 0.0), v_current=(0.5, 0.0),
                 v_plan=(0.5, 0.0)),
        Event(stamp=1.0, source="planner", kind="goal_accepted", message="ok", goal_id="g",
              data={"n": 1}),
        Status(stamp=1.0, service="planner", state="idle", details={"a": [1, 2]}),
        Truth(stamp=1.0, position=(1.0, 2.0), velocity=(0.0, 0.0), current=(0.1, 0.1),
              collided=False, armed=True, mode="GUIDED"),
        Origin(stamp=1.0, latitude=47.3977419, longitude=8.5455938, altitude=488.0),
    ]
    for m in msgs:
        assert decode(type(m), encode(m)) == m


@pytest.mark.parametrize(("kw", "needle"), [
    ({"latitude": 91.0, "longitude": 0.0}, "field 'latitude'"),
    ({"latitude": 0.0, "longitude": -180.5}, "field 'longitude'"),
    ({"latitude": 0.0, "longitude": 0.0, "altitude": math.nan}, "field 'altitude'"),
    ({"latitude": "47", "longitude": 0.0}, "field 'latitude'"),
])
def test_origin_is_validated(kw, needle):
    with pytest.raises(ProtocolError, match=needle):
        Origin(stamp=1.0, **kw)


def test_vectors_must_agree_in_dimension():
    with pytest.raises(ProtocolError, match="velocity"):
        NavState(stamp=1.0, position=(1.0, 2.0), velocity=(0.0, 0.0, 0.0))
    with pytest.raises(ProtocolError, match="level"):
        Event(stamp=1.0, source="x", kind="k", level="fatal")


def test_split_map_update_keeps_order_and_names_each_part():
    from protocol.messages import MAP_UPDATE_CHUNK, split_map_update

    add = [(float(i), 0.0) for i in range(5)]
    parts = split_map_update(stamp=1.0, add=add, remove=[(9.0, 9.0)], id="c", chunk=2)
    assert [(u.id, u.add, u.remove) for u in parts] == [
        ("c#1/4", ((0.0, 0.0), (1.0, 0.0)), ()), ("c#2/4", ((2.0, 0.0), (3.0, 0.0)), ()),
        ("c#3/4", ((4.0, 0.0),), ()), ("c#4/4", (), ((9.0, 9.0),))]
    # the default chunk of 3D positions fits the default 1 MiB input limit
    from protocol.codec import MAX_PAYLOAD, encode
    far = [(-999_999.5 + i * 1e-3, -999_999.5, 999.5) for i in range(MAP_UPDATE_CHUNK)]
    big = split_map_update(stamp=1.0, add=far, id="b")
    assert len(big) == 1 and len(encode(big[0])) < MAX_PAYLOAD
    with pytest.raises(ProtocolError, match="at least one position"):
        split_map_update(stamp=1.0, id="x")
    with pytest.raises(ProtocolError, match="chunk"):
        split_map_update(stamp=1.0, add=add, id="x", chunk=0)


def test_current_estimate_model_sigma_is_the_systematic_part_of_sigma():
    e = CurrentEstimate(stamp=1.0, velocity=(0.5, -0.5), sigma=(0.05, 0.13), model_sigma=(0.03, 0.12))
    assert e.filter_sigma == pytest.approx((0.04, 0.05))
    assert decode(CurrentEstimate, encode(e)) == e
    old = CurrentEstimate(stamp=1.0, velocity=(0.5, -0.5), sigma=(0.05, 0.13))  # a sender before the field
    assert old.model_sigma is None and old.filter_sigma == old.sigma
    for bad in ((0.06, 0.1), (-0.01, 0.1), (0.01,), (math.nan, 0.1)):
        with pytest.raises(ProtocolError, match="model_sigma"):
            CurrentEstimate(stamp=1.0, velocity=(0.5, -0.5), sigma=(0.05, 0.13), model_sigma=bad)
