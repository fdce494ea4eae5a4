"""The vehicle worker wakes the service loop once an engagement's outcome is queued, so the first
setpoint of a goal that engaged the vehicle does not wait for the next tick (docs/performance.md,
"Goal to first setpoint")."""

from __future__ import annotations

import queue
import threading
import time

from protocol.bus import BusConfig, Inbound
from services.controller.core import ControllerSettings
from services.controller.service import WAKE, ControllerConfig, ControllerService, VehicleWorker
from services.controller.vehicle import Engagement

CFG = ControllerConfig(bus=BusConfig(), vehicle="uuv1", mavlink="udpin:127.0.0.1:0", source_system=1,
                       source_component=191, signing_key=None, rate=20.0, settings=ControllerSettings())


class Link:
    target_system, target_component, epoch = 1, 1, 1

    def link_ok(self) -> bool:
        return True

    def request_telemetry(self, deadline: float) -> int:
        return 0

    def request_origin(self) -> None:
        pass

    def param(self, name: str) -> float | None:
        return 1.0

    def origin(self) -> tuple[float, float, float]:
        return (0.0, 0.0, 0.0)

    def engage(self, timeout: float, proceed: object = None) -> Engagement:
        return Engagement(True, "done")


class Bus:
    vehicle, service, dropped = "uuv1", "controller", 0

    def __init__(self) -> None:
        self.inbox: queue.Queue[Inbound] = queue.Queue(maxsize=2)

    def event(self, *a: object, **k: object) -> None:
        pass


def test_an_engagement_outcome_wakes_the_loop_at_once() -> None:
    woke = threading.Event()
    w = VehicleWorker(Link(), CFG, wake=woke.set)  # type: ignore[arg-type]
    w.start()
    try:
        w.request_engage()
        assert woke.wait(5.0)
        kinds = []
        while not w.results.empty():
            kinds.append(w.results.get_nowait()[0])
        assert "engagement" in kinds  # queued before the wake-up
    finally:
        w.close()


def test_the_wake_up_is_an_inbox_item_that_asks_for_a_step_and_a_full_inbox_is_no_error() -> None:
    bus = Bus()
    svc = ControllerService(bus, None, CFG)  # type: ignore[arg-type]
    svc._wake()
    item = bus.inbox.get_nowait()
    assert item.tag == WAKE and svc.handle(item) is True and svc.errors == 0
    for _ in range(3):  # the inbox holds 2: the third wake-up is dropped quietly
        svc._wake()
    assert bus.inbox.qsize() == 2
    assert svc.handle(Inbound("plan", b"\x80", "uuv/uuv1/plan", time.time())) is False  # not a wake-up
