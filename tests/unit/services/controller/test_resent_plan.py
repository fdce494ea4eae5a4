"""ControllerService.handle: the planner's re-sent copy of the plan being flown is not decoded again
(docs/performance.md, "Starved CPU"); a new plan, or the same bytes once another plan was flown, is."""

from __future__ import annotations

import time

import pytest

from protocol.bus import BusConfig, Inbound
from protocol.codec import encode
from protocol.messages import Plan
from services.controller import service
from services.controller.core import ControllerSettings
from services.controller.service import ControllerConfig, ControllerService


class Bus:
    vehicle, service, dropped = "uuv1", "controller", 0

    def event(self, *a: object, **k: object) -> None:
        pass


def plan(gid: str, seq: int = 1) -> bytes:
    return encode(Plan(stamp=time.time(), goal_id=gid, waypoints=((0.0, 0.0), (5.0, 5.0), (9.0, 5.0)),
                       length=11.07, method="field", speed=1.0, seq=seq, reason="goal"))


@pytest.fixture
def svc() -> ControllerService:
    cfg = ControllerConfig(bus=BusConfig(), vehicle="uuv1", mavlink="udpin:127.0.0.1:0", source_system=1,
                           source_component=191, signing_key=None, rate=20.0, settings=ControllerSettings())
    return ControllerService(Bus(), None, cfg)  # type: ignore[arg-type]


def test_a_resent_copy_is_not_decoded(svc, monkeypatch):
    decoded: list[str] = []
    real = service.decode

    def counting(cls, payload, **kw):
        decoded.append(cls.__name__)
        return real(cls, payload, **kw)
    monkeypatch.setattr(service, "decode", counting)
    a, b = plan("a"), plan("b")
    assert svc.handle(Inbound("plan", a, "uuv/uuv1/plan", time.time()))
    assert not svc.handle(Inbound("plan", a, "uuv/uuv1/plan", time.time()))
    assert decoded == ["Plan"] and svc.core.plan is not None and svc.core.plan.goal_id == "a"
    assert svc.handle(Inbound("plan", b, "uuv/uuv1/plan", time.time()))
    assert svc.core.plan.goal_id == "b"
    # a's bytes again once b is flown: decoded and judged by the core (adopted: a plan other than b's)
    assert svc.handle(Inbound("plan", a, "uuv/uuv1/plan", time.time()))
    assert decoded == ["Plan"] * 3 and svc.core.plan.goal_id == "a"
