"""A small Zenoh client for tests that run inside a network namespace (tests/sitl/test_shore_link.py):

    python -m tests.support.netprobe --connect ENDPOINT --vehicle ID

It prints one JSON line per sample of the vehicle's nav, setpoint and event keys and per
liveliness change (``{"t": monotonic [s], "kind": ...}``; CLOCK_MONOTONIC is shared by every
network namespace, so the test compares these times with its own), and reads commands on stdin:
``goal X Y ID`` puts a Goal (CongestionControl.BLOCK) and answers ``{"kind": "sent"}``;
``put KEY`` puts :data:`MARKER` on KEY (a sample of it on the plan or goal key is printed with
``marker: true``); ``quit`` (or end of input, SIGINT, SIGTERM) closes its Zenoh connection and exits 0.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from typing import Any

import zenoh

from protocol import keys
from protocol.bus import BusConfig, open_session
from protocol.codec import ENCODING, decode, encode
from protocol.errors import ProtocolError
from protocol.messages import Event, Goal, NavState, Setpoint
from protocol.signals import stop_on_signals

MARKER = b"netprobe-marker"
_out = threading.Lock()


def emit(kind: str, **data: Any) -> None:
    line = json.dumps({"t": time.monotonic(), "kind": kind, **data})
    with _out:
        sys.stdout.write(line + "\n")
        sys.stdout.flush()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.support.netprobe")
    p.add_argument("--connect", required=True)
    p.add_argument("--vehicle", default=keys.DEFAULT_VEHICLE)
    ns = p.parse_args(argv)
    v = keys.check_vehicle(ns.vehicle)
    stop = stop_on_signals()

    def on_nav(sample: zenoh.Sample) -> None:
        try:
            n = decode(NavState, sample.payload.to_bytes())
        except ProtocolError:
            return
        emit("nav", position=list(n.position), stamp=n.stamp)

    def on_setpoint(sample: zenoh.Sample) -> None:
        try:
            sp = decode(Setpoint, sample.payload.to_bytes())
        except ProtocolError:
            return
        emit("setpoint", goal_id=sp.goal_id)

    def on_event(sample: zenoh.Sample) -> None:
        try:
            e = decode(Event, sample.payload.to_bytes())
        except ProtocolError:
            return
        emit("event", event=e.kind, goal_id=e.goal_id, source=e.source)

    def on_alive(sample: zenoh.Sample) -> None:
        emit("alive", name=str(sample.key_expr).rsplit("/", 1)[-1],
             up=sample.kind == zenoh.SampleKind.PUT)

    def on_any(sample: zenoh.Sample) -> None:
        emit("sample", key=str(sample.key_expr), marker=bytes(sample.payload.to_bytes()) == MARKER)

    with open_session(BusConfig(connect=(ns.connect,))) as s:
        subs = [s.declare_subscriber(keys.nav(v), on_nav),
                s.declare_subscriber(keys.setpoint(v), on_setpoint),
                s.declare_subscriber(keys.event(v), on_event),
                s.declare_subscriber(keys.plan(v), on_any),
                s.declare_subscriber(keys.goal(v), on_any),
                s.liveliness().declare_subscriber(keys.alive_all(v), on_alive, history=True)]
        emit("ready")

        def commands() -> None:
            for line in sys.stdin:
                words = line.split()
                if not words:
                    continue
                if words[0] == "quit":
                    break
                if words[0] == "goal" and len(words) == 4:
                    goal = Goal(stamp=time.time(), position=(float(words[1]), float(words[2])),
                                id=words[3])
                    s.put(keys.goal(v), encode(goal), encoding=zenoh.Encoding(ENCODING),
                          congestion_control=zenoh.CongestionControl.BLOCK)
                    emit("sent", goal_id=words[3])
                elif words[0] == "put" and len(words) == 2:
                    s.put(words[1], MARKER, congestion_control=zenoh.CongestionControl.BLOCK)
                    emit("sent", key=words[1])
                else:
                    emit("error", message=f"unknown command {line.strip()!r}: use goal X Y ID, put KEY "
                                          "or quit")
            stop.set()

        threading.Thread(target=commands, daemon=True).start()
        while not stop.wait(0.2):
            pass
        for sub in subs:
            sub.undeclare()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
