"""MCAP recordings (deploy/record.py): what is written reads back as the same messages, with schemas."""

from __future__ import annotations

import inspect
import io
import json
import re
from pathlib import Path

from mcap.reader import make_reader

from deploy.record import McapRecorder, decode_keyed, json_schema, message_class, read_recording
from protocol import keys
from protocol.codec import encode
from protocol.messages import (
    Cancel,
    CurrentEstimate,
    CurrentField,
    Dvl,
    Event,
    Goal,
    MapUpdate,
    Message,
    NavState,
    Origin,
    Plan,
    Resume,
    Setpoint,
    Truth,
)

ICD = Path(__file__).resolve().parents[3] / "docs" / "ICD.md"

NAV = NavState(stamp=100.0, position=(1.0, 2.0, 3.0), velocity=(0.5, 0.0, 0.0), armed=True, mode="GUIDED")
PLAN = Plan(stamp=100.5, goal_id="g", waypoints=((1.0, 2.0), (3.0, 4.0)), length=2.8284, method="field",
            speed=1.0)
EVENT = Event(stamp=101.0, source="planner", kind="plan_ready", message="plan 0", goal_id="g")


def test_message_class_by_key():
    assert message_class("uuv/uuv1/nav") is NavState
    assert message_class("uuv/v-2/sim/truth") is Truth
    assert message_class("uuv/uuv1/setpoint") is Setpoint
    assert message_class("uuv/uuv1/status/planner") is None
    assert message_class("other/uuv1/nav") is None


def test_decode_by_key():
    assert decode_keyed("uuv/uuv1/nav", encode(NAV)) == NAV
    assert decode_keyed("uuv/uuv1/nav", b"\xc1garbage") is None
    assert decode_keyed("uuv/uuv1/status/planner", encode(NAV)) is None


def test_schema_names_fields_and_required():
    s = json_schema(Goal)
    assert s["title"] == "Goal" and s["required"] == ["stamp", "position"]
    assert s["properties"]["position"] == {"type": "array", "items": {"type": "number"}}
    assert s["properties"]["speed"]["anyOf"][1] == {"type": "null"}
    assert json_schema(Plan)["properties"]["waypoints"]["items"]["type"] == "array"


def test_round_trip(tmp_path):
    buf = io.BytesIO()
    rec = McapRecorder(buf)
    assert rec.write("uuv/uuv1/nav", encode(NAV), 100.01)
    assert rec.write("uuv/uuv1/plan", encode(PLAN), 100.51)
    assert rec.write("uuv/uuv1/event", encode(EVENT), 101.01)
    assert not rec.write("uuv/uuv1/nav", b"\xc1garbage", 101.02)
    assert not rec.write("uuv/uuv1/alive/planner", b"", 101.03)
    rec.finish()
    assert (rec.stats.written, rec.stats.undecodable) == (3, 2)
    path = tmp_path / "r.mcap"
    path.write_bytes(buf.getvalue())
    got = list(read_recording(path))
    assert [r.key for r in got] == ["uuv/uuv1/nav", "uuv/uuv1/plan", "uuv/uuv1/event"]
    assert [r.message for r in got] == [NAV, PLAN, EVENT]
    assert [r.log_time for r in got] == [100.01, 100.51, 101.01]
    # any MCAP reader sees a JSON channel per key with a JSON Schema per message type
    summary = make_reader(io.BytesIO(buf.getvalue())).get_summary()
    assert summary is not None
    assert {c.topic: c.message_encoding for c in summary.channels.values()} == {
        "uuv/uuv1/nav": "json", "uuv/uuv1/plan": "json", "uuv/uuv1/event": "json"}
    schemas = {s.name: json.loads(s.data) for s in summary.schemas.values()}
    assert set(schemas) == {"NavState", "Plan", "Event"}
    assert all(s.encoding == "jsonschema" for s in summary.schemas.values())


#: one message of each type a key of the contract carries
SAMPLES: dict[str, Message] = {m.KIND: m for m in (
    Goal(stamp=1.0, position=(9.0, 9.0), id="g"),
    MapUpdate(stamp=1.0, add=((3.0, 4.0),), id="m"),
    Cancel(stamp=1.0, goal_id="g", reason="test"),
    Resume(stamp=1.0, goal_id="g"),
    PLAN, NAV, EVENT,
    Origin(stamp=1.0, latitude=47.0, longitude=8.0, altitude=2.5),
    CurrentEstimate(stamp=1.0, velocity=(0.1, -0.2), sigma=(0.01, 0.01), samples=3, source="dvl"),
    Setpoint(stamp=1.0, goal_id="g", v_desired=(1.0, 0.0), v_current=(0.1, 0.0), v_plan=(0.9, 0.0)),
    Truth(stamp=1.0, position=(1.0, 2.0), velocity=(0.5, 0.0), current=(0.1, 0.0), collided=False,
          armed=True, mode="GUIDED"),
    Dvl(stamp=1.0, valid=True, bottom_velocity=(0.5, 0.0, 0.01), altitude=4.0, fom=0.003, dt=0.18,
        beams_valid=(True, True, True, True)),
    CurrentField.from_array([[[0.5, 0.0], [0.25, -0.125]], [[0.0, 0.0], [1.0, 2.0]]], stamp=1.0, id="f1",
                            origin=(-1.0, 2.0), spacing=(5.0, 5.0), valid_until=10.0),
)}


def icd_keys() -> dict[str, str]:
    """The ICD's key table: key (``{v}`` as ``uuv1``) -> payload, for keys that carry a message."""
    text = ICD.read_text(encoding="utf-8")
    table = text.split("## Zenoh key expressions", 1)[1].split("\n## ", 1)[0]
    rows = re.findall(r"^\| `(uuv/\{v\}/[^`]+)` \| [^|]+ \| ([^|]+?) \|", table, flags=re.M)
    assert len(rows) >= 12, rows  # the table was found
    return {key.replace("{v}", "uuv1"): payload for key, payload in rows if "{service}" not in key}


def test_every_key_of_the_contract_is_recorded_and_decodes(tmp_path):
    table = icd_keys()
    assert {"uuv/uuv1/origin", "uuv/uuv1/cancel", "uuv/uuv1/resume"} <= set(table)
    buf = io.BytesIO()
    rec = McapRecorder(buf)
    for key, payload in table.items():
        assert message_class(key) is not None, f"{key} ({payload}) is not recorded"
        assert message_class(key).KIND == payload, key
        assert rec.write(key, encode(SAMPLES[payload]), 2.0), key
    rec.finish()
    assert (rec.stats.written, rec.stats.undecodable) == (len(table), 0)
    path = tmp_path / "all.mcap"
    path.write_bytes(buf.getvalue())
    got = {r.key: r.message for r in read_recording(path)}
    assert got == {key: SAMPLES[payload] for key, payload in table.items()}


def test_every_key_function_has_its_payload():
    """A key built by protocol/keys.py for one vehicle is in keys.PAYLOADS (so it is recorded),
    unless it is a wildcard, a status queryable or a liveliness token."""
    single = {name for name, fn in vars(keys).items()
              if inspect.isfunction(fn) and fn.__module__ == keys.__name__
              and list(inspect.signature(fn).parameters) == ["vehicle"] and name != "check_vehicle"
              and "*" not in fn("uuv1")}
    assert single == {fn.__name__ for fn in keys.PAYLOADS}
    assert set(keys.PAYLOADS.values()) <= set(SAMPLES)
