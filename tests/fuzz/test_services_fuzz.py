"""The services' ``handle()`` with a fake Bus that only records what would be published.

Every input tag of each service gets generated payloads: valid messages of the right and of
the wrong class, near-valid maps, JSON text, arbitrary bytes and payloads over the size limit.
Invariants: nothing escapes ``handle()``; no input reaches the "internal error" path (the
cores and decoders answer every input); every recorded event is a valid Event; a goal or map
update that is answered with a rejection publishes no plan and leaves goal, plan and map as
they were; an unknown Goal field is warned about once.
"""

from __future__ import annotations

import functools
import logging
import time
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from protocol.bus import BusConfig, Inbound
from protocol.codec import encode
from protocol.messages import (
    CurrentEstimate,
    Event,
    Goal,
    MapUpdate,
    Message,
    NavState,
    Origin,
    Plan,
    Status,
)
from services.controller.core import ControllerSettings
from services.controller.service import ControllerConfig, ControllerService
from services.estimator.service import EstimatorConfig, EstimatorService
from services.planner.mission import PlannerSettings
from services.planner.service import PlannerConfig, PlannerService
from tests.fuzz.strategies import (
    ALL_MESSAGES,
    COUNT,
    estimates,
    events,
    goals,
    map_updates,
    navs,
    near_valid,
    pack,
    plans,
    to_json,
    trees,
)

SVC = settings(max_examples=150, deadline=None, derandomize=True,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                      HealthCheck.function_scoped_fixture])
LIMIT = 4096  # [bytes] payload limit configured for the planner under test


class FakeBus:
    """Records publish/event calls; events are built as real Events (so they are validated)."""

    def __init__(self, vehicle: str = "uuv1", service: str = "test") -> None:
        self.vehicle, self.service = vehicle, service
        self.published: list[tuple[str, Message]] = []
        self.events: list[Event] = []
        self.dropped = 0

    def publish(self, key: str, msg: Message, *, reliable: bool = False) -> None:
        assert isinstance(msg, Message)
        encode(msg)
        self.published.append((key, msg))

    def event(self, kind: str, message: str, *, level: str = "info", goal_id: str | None = None,
              now: float | None = None, **data: Any) -> Event:
        ev = Event(stamp=time.time() if now is None else now, source=self.service, kind=kind,
                   level=level, message=message, goal_id=goal_id, data=data)
        encode(ev)
        self.events.append(ev)
        return ev

    def uptime(self) -> float:
        return 1.0


@functools.cache
def payloads(right: st.SearchStrategy[Message], cls: type[Message],
             json_too: bool = False) -> st.SearchStrategy[bytes]:
    others = st.sampled_from(ALL_MESSAGES).flatmap(near_valid).map(pack)
    out = [right.map(encode), right.map(encode), near_valid(cls).map(pack), others,
           trees().map(pack), st.binary(max_size=100),
           right.map(encode).flatmap(lambda b: st.integers(0, len(b)).map(lambda n: b[:n]))]
    if json_too:
        out += [right.map(lambda m: to_json({k: v for k, v in m.to_dict().items()}) or b"{"),
                near_valid(cls).map(lambda d: to_json(d) or b"{"),
                right.map(lambda m: to_json({**m.to_dict(), "colour": "red"}) or b"{"),
                st.just(b'{"position": [1, 2], "pad": "' + b"x" * (LIMIT + 1) + b'"}'),
                st.just(b'{"position": "9,9"}'), st.just(b'{"position": [NaN, 1]}')]
    return st.one_of(*out)


def item(tag: str, payload: bytes) -> Inbound:
    return Inbound(tag, payload, f"uuv/uuv1/{tag}", time.time())


@pytest.fixture
def no_internal_errors(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Fail on the services' catch-all path (log.exception)."""
    hits: list[str] = []
    for mod in ("services.planner.service", "services.controller.service"):
        logger = logging.getLogger(mod.rsplit(".", 1)[0])
        monkeypatch.setattr(logger, "exception", lambda *a, **k: hits.append(str(a)))
    return hits


# --------------------------------------------------------------------------- planner
OCC = np.zeros((8, 6), dtype=bool)
OCC[3:5, 1:4] = True
OCC[6, :] = True


def planner() -> PlannerService:
    cfg = PlannerConfig(bus=BusConfig(), vehicle="uuv1", occupancy=OCC,
                        settings=PlannerSettings(nav_timeout=1e13), state_file=None, republish=1.0,
                        max_payload=LIMIT)
    svc = PlannerService(FakeBus(service="planner"), cfg)  # type: ignore[arg-type]
    return svc


def planner_items() -> st.SearchStrategy[list[tuple[str, bytes]]]:
    nav_here = st.builds(NavState, stamp=st.floats(1.6e9, 1.8e9), position=st.tuples(
        st.floats(0, 2), st.floats(0, 5)), velocity=st.just((0.0, 0.0))).map(encode)
    one = st.one_of(
        st.tuples(st.just("goal"), payloads(goals(2), Goal, json_too=True)),
        st.tuples(st.just("map"), payloads(map_updates(2), MapUpdate, json_too=True)),
        st.tuples(st.just("nav"), payloads(navs(2), NavState)),
        st.tuples(st.just("nav"), nav_here),
        st.tuples(st.just("event"), payloads(events(), Event)),
        st.tuples(st.just("origin"), st.builds(Origin, stamp=st.floats(1.6e9, 1.8e9),
                                               latitude=st.floats(-90, 90), longitude=st.floats(-180, 180),
                                               altitude=st.floats(-100, 100)).map(encode)),
        st.tuples(st.just("origin"), st.binary(max_size=20)),
        st.tuples(st.sampled_from(["alive", "bogus"]), st.binary(max_size=20)),
    )
    return st.lists(one, min_size=1, max_size=10)


@SVC
@given(items=planner_items())
def test_planner_service(no_internal_errors: list[str], items: list[tuple[str, bytes]]) -> None:
    svc = planner()
    bus: FakeBus = svc.bus  # type: ignore[assignment]
    for tag, payload in items:
        COUNT[f"PlannerService.{tag}"] += 1
        before: Status = svc.status()
        occ = svc.core.occ.tobytes()
        active = svc.core.active
        n_ev, n_pub = len(bus.events), len(bus.published)
        svc.handle(item(tag, payload))
        new = [e.kind for e in bus.events[n_ev:]]
        if tag in ("event", "origin"):  # no event (forgeable) and no Origin (map in metres) ends a goal
            assert svc.core.active is active
        if ("goal_rejected" in new and tag == "goal") or ("map_rejected" in new and tag == "map"):
            after = svc.status()
            assert svc.core.active is active
            assert after.details["goal_id"] == before.details["goal_id"]
            assert after.details["plan_seq"] == before.details["plan_seq"]
            assert svc.core.occ.tobytes() == occ
            assert len(bus.published) == n_pub, "a rejected input published a plan"
            rej = next(e for e in bus.events[n_ev:] if e.kind.endswith("_rejected"))
            assert rej.level == "warning" and len(rej.message) > 10
    assert not no_internal_errors, no_internal_errors
    assert not [e for e in bus.events if e.kind == "error"]
    warned = [e.message for e in bus.events if e.message.startswith("ignoring unknown Goal field")]
    assert len(warned) == len(set(warned)), "an unknown field was warned about twice"


# --------------------------------------------------------------------------- controller
def controller() -> ControllerService:
    cfg = ControllerConfig(bus=BusConfig(), vehicle="uuv1", mavlink="udpin:127.0.0.1:0",
                           source_system=1, source_component=191, signing_key=None, rate=20.0,
                           settings=ControllerSettings())
    return ControllerService(FakeBus(service="controller"), None, cfg)  # type: ignore[arg-type]


@SVC
@given(items=st.lists(st.one_of(
    st.tuples(st.just("plan"), payloads(plans(), Plan)),
    st.tuples(st.just("current"), payloads(estimates(), CurrentEstimate)),
    st.tuples(st.just("event"), payloads(events(), Event)),
    st.tuples(st.sampled_from(["alive", "nav", "bogus"]), st.binary(max_size=20)),
), min_size=1, max_size=10))
def test_controller_service(no_internal_errors: list[str], items: list[tuple[str, bytes]]) -> None:
    svc = controller()
    for tag, payload in items:
        COUNT[f"ControllerService.{tag}"] += 1
        plan = svc.core.plan
        adopted = svc.handle(item(tag, payload))
        if tag != "plan" or not adopted:
            assert svc.core.plan is plan or tag == "event"
    assert not no_internal_errors, no_internal_errors


# --------------------------------------------------------------------------- estimator
def nav_payloads(n: int) -> st.SearchStrategy[bytes]:
    """Payloads for the nav input of an ``n``-D estimator (cached: built once, not per draw)."""
    return payloads(navs(n), NavState)


@SVC
@given(items=st.lists(st.sampled_from([2, 3]).flatmap(nav_payloads), min_size=1, max_size=12))
def test_estimator_service(items: list[bytes]) -> None:
    svc = EstimatorService(FakeBus(service="estimator"), EstimatorConfig(bus=BusConfig(),  # type: ignore[arg-type]
                                                                         vehicle="uuv1"))
    for payload in items:
        COUNT["EstimatorService.nav"] += 1
        f = svc.filter
        x = None if f is None else (f.x.copy(), f.P.copy(), f.samples)
        bad = svc.bad
        svc.handle(item("nav", payload))
        if svc.bad > bad and f is not None and svc.filter is f:
            assert x is not None
            assert np.array_equal(f.x, x[0]) and np.array_equal(f.P, x[1]) and f.samples == x[2]
        est = svc.estimate(time.time())  # always publishable
        encode(est)
    assert svc.status() is not None
