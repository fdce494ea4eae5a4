"""``uuv foxglove``: a Foxglove WebSocket server showing one vehicle live (foxglove-sdk, the
optional extra ``.[foxglove]``). Open ``ws://HOST:PORT`` in Foxglove (Open connection → Foxglove
WebSocket) or Lichtblick: both subprotocols, ``foxglove.sdk.v1`` and the legacy
``foxglove.websocket.v1``, are accepted (:mod:`deploy.foxglove_shim`). Channels: every bus key as
it is (JSON with the message's JSON Schema) and the Foxglove-schema topics of
:mod:`deploy.foxglove_map` (pose, true pose, plan, current, log, map, tf).
"""

from __future__ import annotations

import json
import queue
import threading
import time
from typing import Any

import zenoh

from deploy.foxglove_map import SCHEMAS, FoxgloveMapper
from deploy.foxglove_shim import HandshakeShim
from deploy.record import decode_keyed, json_schema
from protocol import keys
from protocol.scenario import Scenario


class LiveView:
    """Owns the foxglove channels; :meth:`handle` is called from one thread only."""

    def __init__(self, foxglove: Any, context: Any, vehicle: str) -> None:
        self._fg = foxglove
        self._ctx = context
        self.mapper = FoxgloveMapper(vehicle)
        self._channels: dict[str, Any] = {}
        self.sent = 0

    def _channel(self, topic: str, schema_name: str, schema: dict[str, Any]) -> Any:
        ch = self._channels.get(topic)
        if ch is None:
            sch = self._fg.Schema(name=schema_name, encoding="jsonschema", data=json.dumps(schema).encode())
            ch = self._fg.Channel(topic, schema=sch, message_encoding="json", context=self._ctx)
            self._channels[topic] = ch
        return ch

    def log(self, topic: str, schema_name: str, obj: dict[str, Any], schema: dict[str, Any]) -> None:
        self._channel(topic, schema_name, schema).log(json.dumps(obj, separators=(",", ":")))
        self.sent += 1

    def handle(self, key: str, payload: bytes) -> None:
        msg = decode_keyed(key, payload)
        if msg is None:
            return
        self.log(key, msg.KIND, msg.to_dict(), json_schema(type(msg)))
        for topic, name, obj in self.mapper.map(msg):
            self.log(topic, name, obj, SCHEMAS[name])

    def statics(self, scenario: Scenario | None) -> None:
        now = time.time()
        for topic, name, obj in self.mapper.static(now):
            self.log(topic, name, obj, SCHEMAS[name])
        if scenario is not None:
            origin = getattr(scenario, "origin", None) or (0.0, 0.0, 0.0)
            for topic, name, obj in self.mapper.grid(scenario.occupancy(), scenario.cell_size, origin, now):
                self.log(topic, name, obj, SCHEMAS[name])


def serve(session: zenoh.Session, vehicle: str, stop: threading.Event, *, host: str, port: int,
          scenario: Scenario | None = None, on_start: Any = None) -> int:
    """Serve until ``stop``; returns the number of messages sent to the server."""
    import foxglove

    ctx = foxglove.Context()
    # the SDK's server on a loopback port behind the shim, which also lets in clients that offer
    # only the legacy subprotocol foxglove.websocket.v1 (Lichtblick, older Foxglove)
    server = foxglove.start_server(name=f"uuv {vehicle}", host="127.0.0.1", port=0, context=ctx)
    try:
        shim = HandshakeShim(host, port, server.port)
    except OSError:
        server.stop()
        raise
    view = LiveView(foxglove, ctx, vehicle)
    inbox: queue.Queue[tuple[str, bytes]] = queue.Queue(maxsize=10_000)

    def on_sample(sample: zenoh.Sample) -> None:  # hand on only
        try:
            inbox.put_nowait((str(sample.key_expr), bytes(sample.payload.to_bytes())))
        except queue.Full:
            pass

    sub = session.declare_subscriber(f"{keys.ROOT}/{keys.check_vehicle(vehicle)}/**", on_sample)
    try:
        view.statics(scenario)
        if on_start is not None:
            on_start(shim.port)
        last_static = time.monotonic()
        while not stop.is_set():
            try:
                view.handle(*inbox.get(timeout=0.2))
            except queue.Empty:
                pass
            if time.monotonic() - last_static > 2.0:  # late viewers get the map and tf too
                view.statics(scenario)
                last_static = time.monotonic()
    finally:
        sub.undeclare()
        shim.stop()
        server.stop()
    return view.sent
