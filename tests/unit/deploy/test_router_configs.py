"""The sample router configurations (deploy/zenohd-*.json5) as zenoh reads them, and what the vehicle's router
lets cross its uplink (docs/deployment.md, "What crosses the uplink")."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import zenoh

from protocol import keys

DEPLOY = Path(__file__).resolve().parents[3] / "deploy"

#: Keys the vehicle's services publish continuously (the newest sample replaces the previous one): each must
#: be downsampled on the uplink. The other vehicle-side keys (plan, event, origin) cross whole.
STREAMS = (keys.nav, keys.setpoint, keys.current, keys.dvl, keys.truth)
#: Keys only the shore puts (orders): let in from the uplink, never sent up.
ORDERS = (keys.goal, keys.map_update, keys.cancel, keys.resume, keys.current_field)
V = "uuvX"


def _vehicle_router() -> tuple[list[dict], list[dict]]:
    c = zenoh.Config.from_file(str(DEPLOY / "zenohd-vehicle.json5"))
    return json.loads(c.get_json("downsampling")), json.loads(c.get_json("access_control"))["rules"]


def _pattern(fn) -> str:  # type: ignore[no-untyped-def]
    """The key of every vehicle, as the router's rules spell it (``uuv/*/...``)."""
    return fn(V).replace(f"/{V}/", "/*/", 1)


@pytest.mark.parametrize("path", sorted(DEPLOY.glob("zenohd*.json5")), ids=lambda p: p.name)
def test_every_sample_router_configuration_loads(path: Path) -> None:
    zenoh.Config.from_file(str(path))


def test_every_vehicle_telemetry_key_crosses_the_uplink_and_orders_do_not_go_up() -> None:
    _, rules = _vehicle_router()
    up = next(r for r in rules if r["id"] == "to-shore")["key_exprs"]
    telemetry = [fn for fn in keys.PAYLOADS if fn not in ORDERS]
    missing = [_pattern(fn) for fn in telemetry if _pattern(fn) not in up]
    assert not missing, f"vehicle keys the uplink does not carry: {missing}"
    assert not [_pattern(fn) for fn in ORDERS if _pattern(fn) in up]
    down = next(r for r in rules if r["id"] == "shore-orders")["key_exprs"]
    assert sorted(down) == sorted(_pattern(fn) for fn in ORDERS)


def test_every_continuous_stream_is_downsampled_on_the_uplink() -> None:
    downsampling, _ = _vehicle_router()
    (uplink,) = [d for d in downsampling if d["id"] == "uplink-telemetry"]
    rates = {r["key_expr"]: r["freq"] for r in uplink["rules"]}
    assert uplink["flows"] == ["egress"] and uplink["interfaces"] == ["tether0"]
    for fn in STREAMS:
        assert 0 < rates.get(_pattern(fn), 0) <= 5.0, f"{_pattern(fn)} is not downsampled on the uplink"
    assert _pattern(keys.plan) not in rates and _pattern(keys.event) not in rates  # plans, events: whole
