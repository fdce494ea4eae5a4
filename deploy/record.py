"""Recordings of the bus as MCAP files, and replay (``uuv record`` / ``uuv replay``).

Every sample under ``uuv/{v}/**`` whose key names a message of the contract (docs/ICD.md, the table
``protocol.keys.PAYLOADS``: goal, map, cancel, resume, plan, nav, origin, current, setpoint, event,
sim/truth) is written to an MCAP file (the robotics log format that Foxglove, the ``mcap`` CLI and
ROS 2 tools read) on a channel named after its key, encoded as JSON with a JSON Schema per message
type, so a viewer decodes it without this project's code. Beside them go the same messages in
Foxglove's own schemas (:mod:`deploy.foxglove_map`, the mapping of the live view ``uuv foxglove``):
pose, true pose, plan, current arrow, log, and the map when a scenario is given, so a recording
opens in Foxglove with the same panels. Log time is the time of reception, publish time the
message's own ``stamp``. Samples that do not decode are counted, not written.

Replay puts each recorded message back on its key in msgpack (the bus's own encoding), in the
recorded order, with the recorded gaps divided by ``speed``.
"""

from __future__ import annotations

import base64
import json
import math
import queue
import threading
import time
import types
import typing
from collections.abc import Callable, Iterator
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Any, BinaryIO

import zenoh
from mcap.reader import make_reader
from mcap.writer import Writer

from deploy.foxglove_map import SCHEMAS as FOXGLOVE_SCHEMAS
from deploy.foxglove_map import FoxgloveMapper
from protocol import keys
from protocol.codec import ENCODING, MAX_PAYLOAD, decode, encode
from protocol.errors import ProtocolError
from protocol.messages import FIELD_MAX_PAYLOAD, CurrentField, Message
from protocol.scenario import Scenario


def _message_types(base: type[Message] = Message) -> Iterator[type[Message]]:
    """Every message type of protocol/messages.py (subclasses of subclasses too)."""
    for cls in base.__subclasses__():
        if not cls.__name__.startswith("_"):
            yield cls
        yield from _message_types(cls)


MESSAGES: dict[str, type[Message]] = {cls.KIND: cls for cls in _message_types()}
#: key suffix (after ``uuv/{v}/``) -> message class, for every key of protocol.keys.PAYLOADS
TOPICS: dict[str, type[Message]] = {
    build(keys.DEFAULT_VEHICLE).split("/", 2)[2]: MESSAGES[kind] for build, kind in keys.PAYLOADS.items()
}
BY_KIND = {cls.KIND: cls for cls in TOPICS.values()}
PROFILE = "uuv-cbnnp"


def message_class(key: str) -> type[Message] | None:
    """The message class of a bus key ``uuv/{v}/...``, or None."""
    parts = key.split("/", 2)
    if len(parts) != 3 or parts[0] != keys.ROOT:
        return None
    return TOPICS.get(parts[2])


def decode_keyed(key: str, payload: bytes) -> Message | None:
    """The message of a sample on bus key ``key`` (its class by :func:`message_class`), or None
    when the key names no message or the payload does not decode."""
    cls = message_class(key)
    if cls is None:
        return None
    try:
        return decode(cls, payload, max_bytes=FIELD_MAX_PAYLOAD if cls is CurrentField else MAX_PAYLOAD)
    except ProtocolError:
        return None


# --------------------------------------------------------------------------- schemas
def _json_type(tp: Any) -> dict[str, Any]:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        sub = _json_type(inner[0]) if len(inner) == 1 else {}
        return {"anyOf": [sub, {"type": "null"}]}
    if tp is float:
        return {"type": "number"}
    if tp is int:
        return {"type": "integer"}
    if tp is bool:
        return {"type": "boolean"}
    if tp is str:
        return {"type": "string"}
    if tp is bytes:  # CurrentField.data: base64 text in JSON
        return {"type": "string", "contentEncoding": "base64"}
    if origin is tuple:
        item = args[0] if args else Any
        return {"type": "array", "items": _json_type(item)}
    if origin is dict or tp is dict:
        return {"type": "object"}
    return {}


def json_schema(cls: type[Message]) -> dict[str, Any]:
    """A JSON Schema (draft 2020-12) of ``cls``'s wire form."""
    hints = typing.get_type_hints(cls)
    props: dict[str, Any] = {"schema": {"type": "integer"}}
    required = []
    for f in fields(cls):
        props[f.name] = _json_type(hints[f.name])
        if f.default is MISSING and f.default_factory is MISSING:
            required.append(f.name)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": cls.KIND,
            "type": "object", "properties": props, "required": required}


def _json_bytes(v: Any) -> str:
    """Bytes in a message (CurrentField.data) as base64 text, the form the message reads back."""
    if isinstance(v, (bytes, bytearray, memoryview)):
        return base64.b64encode(bytes(v)).decode("ascii")
    raise TypeError(f"{type(v).__name__} is not JSON serialisable")


# --------------------------------------------------------------------------- writing
@dataclass
class RecordStats:
    written: int = 0
    undecodable: int = 0
    dropped: int = 0


class McapRecorder:
    """Writes decoded bus messages to an MCAP stream; one thread calls :meth:`write`."""

    def __init__(self, out: BinaryIO, mapper: FoxgloveMapper | None = None) -> None:
        self._w = Writer(out)
        self._w.start(profile=PROFILE, library="uuv-cbnnp record")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._seq = 0
        self.mapper = mapper
        self.stats = RecordStats()

    def _channel(self, topic: str, name: str, schema: dict[str, Any], metadata: dict[str, str]) -> int:
        ch = self._channels.get(topic)
        if ch is None:
            sid = self._schemas.get(name)
            if sid is None:
                sid = self._w.register_schema(name, "jsonschema", json.dumps(schema).encode())
                self._schemas[name] = sid
            ch = self._w.register_channel(topic, "json", sid, metadata)
            self._channels[topic] = ch
        return ch

    def _add(self, ch: int, obj: dict[str, Any], log_time: float, publish_time: float) -> None:
        self._seq += 1
        data = json.dumps(obj, separators=(",", ":"), default=_json_bytes).encode()
        self._w.add_message(ch, log_time=int(log_time * 1e9), data=data,
                            publish_time=int(publish_time * 1e9), sequence=self._seq)

    def write_foxglove(self, outs: list[tuple[str, str, dict[str, Any]]], t: float) -> None:
        """Messages already in Foxglove's schemas (the map, the static transform)."""
        for topic, name, obj in outs:
            self._add(self._channel(topic, name, FOXGLOVE_SCHEMAS[name], {}), obj, t, t)

    def write(self, key: str, payload: bytes, received: float) -> bool:
        """Decode ``payload`` by its key and write it; False (and counted) if it does not decode."""
        msg = decode_keyed(key, payload)
        if msg is None:
            self.stats.undecodable += 1
            return False
        cls = type(msg)
        ch = self._channel(key, cls.KIND, json_schema(cls), {"zenoh_encoding": ENCODING})
        self._add(ch, msg.to_dict(), received, msg.stamp)
        self.stats.written += 1
        if self.mapper is not None:
            for topic, name, obj in self.mapper.map(msg):
                self._add(self._channel(topic, name, FOXGLOVE_SCHEMAS[name], {}), obj, received, msg.stamp)
        return True

    def finish(self) -> None:
        self._w.finish()


def record(session: zenoh.Session, vehicle: str, path: Path, stop: threading.Event,
           *, duration: float = 0.0, on_start: Callable[[], None] | None = None,
           scenario: Scenario | None = None) -> RecordStats:
    """Record ``uuv/{vehicle}/**`` to ``path`` until ``stop`` is set (or ``duration`` [s] passed);
    ``on_start`` is called once the subscriber is declared."""
    inbox: queue.Queue[tuple[str, bytes, float]] = queue.Queue(maxsize=100_000)
    stats_dropped = [0]

    def on_sample(sample: zenoh.Sample) -> None:  # hand on only
        try:
            inbox.put_nowait((str(sample.key_expr), bytes(sample.payload.to_bytes()), time.time()))
        except queue.Full:
            stats_dropped[0] += 1

    end = time.monotonic() + duration if duration > 0 else math.inf
    with open(path, "wb") as f:
        mapper = FoxgloveMapper(vehicle)
        rec = McapRecorder(f, mapper)
        now = time.time()
        rec.write_foxglove(mapper.static(now), now)
        if scenario is not None:
            origin = getattr(scenario, "origin", None) or (0.0, 0.0, 0.0)
            rec.write_foxglove(mapper.grid(scenario.occupancy(), scenario.cell_size, origin, now), now)
        sub = session.declare_subscriber(f"{keys.ROOT}/{keys.check_vehicle(vehicle)}/**", on_sample)
        if on_start is not None:
            on_start()
        try:
            while not stop.is_set() and time.monotonic() < end:
                try:
                    key, payload, t = inbox.get(timeout=0.2)
                except queue.Empty:
                    continue
                rec.write(key, payload, t)
        finally:
            sub.undeclare()
            while True:  # what arrived before the subscriber was undeclared
                try:
                    rec.write(*inbox.get_nowait())
                except queue.Empty:
                    break
            rec.stats.dropped = stats_dropped[0]
            rec.finish()
    return rec.stats


# --------------------------------------------------------------------------- reading
@dataclass(frozen=True, slots=True)
class Recorded:
    key: str
    log_time: float  # [s] UNIX time of reception
    message: Message


def read_recording(path: Path) -> Iterator[Recorded]:
    """The messages of a recording, in log-time order."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, msg in reader.iter_messages(log_time_order=True):
            cls = BY_KIND.get(schema.name) if schema is not None else None  # the bus's own channels
            if cls is None:
                continue
            yield Recorded(channel.topic, msg.log_time / 1e9, cls.from_dict(json.loads(msg.data)))


def replay(session: zenoh.Session, path: Path, stop: threading.Event, *, speed: float = 1.0,
           vehicle: str | None = None) -> int:
    """Put a recording back on the bus (optionally under another vehicle id); the count sent."""
    if not speed > 0:
        raise ValueError("replay speed must be > 0")
    n, t0, w0 = 0, None, time.monotonic()
    for r in read_recording(path):
        if stop.is_set():
            break
        if t0 is None:
            t0 = r.log_time
        wait = (r.log_time - t0) / speed - (time.monotonic() - w0)
        if wait > 0 and stop.wait(wait):
            break
        key = r.key
        if vehicle is not None:
            key = "/".join((keys.ROOT, keys.check_vehicle(vehicle), key.split("/", 2)[2]))
        session.put(key, encode(r.message), encoding=zenoh.Encoding(ENCODING),
                    congestion_control=zenoh.CongestionControl.BLOCK)
        n += 1
    return n
