"""MCAP recordings (deploy/record.py): what is written reads back as the same messages, with schemas."""

from __future__ import annotations

import io
import json

from mcap.reader import make_reader

from deploy.record import McapRecorder, json_schema, message_class, read_recording
from protocol.codec import encode
from protocol.messages import Event, Goal, NavState, Plan, Setpoint, Truth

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
