"""Zenoh key expressions of the contract (docs/ICD.md, "Zenoh key expressions").

This is the only place key expressions are spelled out; services build every key through
these functions.
"""

from __future__ import annotations

import re
from collections.abc import Callable

from protocol.errors import ProtocolError

DEFAULT_VEHICLE = "uuv1"
ROOT = "uuv"
SERVICES = ("planner", "estimator", "controller", "sim")
#: processes beside the mission's services, with their own accounts: the DVL client (services.dvl)
PERIPHERALS = ("dvl",)

_SEGMENT = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")


def check_vehicle(vehicle: str) -> str:
    """Return ``vehicle`` if it is a valid single key segment, else raise ProtocolError."""
    if not isinstance(vehicle, str) or not _SEGMENT.match(vehicle):
        raise ProtocolError(
            f"vehicle id {vehicle!r} is not one key segment: use 1-64 letters, digits, '_' or '-'",
            field="vehicle",
        )
    return vehicle


def _k(vehicle: str, *rest: str) -> str:
    return "/".join((ROOT, check_vehicle(vehicle), *rest))


def goal(vehicle: str) -> str:
    return _k(vehicle, "goal")


def cancel(vehicle: str) -> str:
    """Operator: stop pursuing the current goal (Cancel)."""
    return _k(vehicle, "cancel")


def resume(vehicle: str) -> str:
    """Operator: continue a goal the controller suspended after an override (Resume)."""
    return _k(vehicle, "resume")


def map_update(vehicle: str) -> str:
    return _k(vehicle, "map")


def plan(vehicle: str) -> str:
    return _k(vehicle, "plan")


def nav(vehicle: str) -> str:
    return _k(vehicle, "nav")


def origin(vehicle: str) -> str:
    """The vehicle's EKF origin (Origin), published by the controller."""
    return _k(vehicle, "origin")


def current(vehicle: str) -> str:
    return _k(vehicle, "current")


def current_field(vehicle: str) -> str:
    """A water-current field (CurrentField: a forecast, a model, a file) for the planner's time / energy
    goals, put by an operator's tool (``python -m deploy.current_field``)."""
    return _k(vehicle, "current_field")


def setpoint(vehicle: str) -> str:
    return _k(vehicle, "setpoint")


def event(vehicle: str) -> str:
    return _k(vehicle, "event")


def truth(vehicle: str) -> str:
    return _k(vehicle, "sim", "truth")


def dvl(vehicle: str) -> str:
    """The DVL's reports (Dvl), published by the DVL client (services.dvl)."""
    return _k(vehicle, "dvl")


#: The message each key of one vehicle carries (docs/ICD.md, the key table's "payload": a message
#: type of protocol/messages.py, by its KIND), by the function that builds the key: every key a
#: recording (deploy/record.py) holds. Not here: ``status`` (a queryable: replies, not samples)
#: and ``alive`` (liveliness tokens, no payload). A new key gets its entry here or a test fails.
PAYLOADS: dict[Callable[[str], str], str] = {
    goal: "Goal", map_update: "MapUpdate", cancel: "Cancel", resume: "Resume", plan: "Plan",
    nav: "NavState", origin: "Origin", current: "CurrentEstimate", current_field: "CurrentField",
    setpoint: "Setpoint",
    event: "Event", truth: "Truth", dvl: "Dvl",
}


def status(vehicle: str, service: str) -> str:
    return _k(vehicle, "status", check_vehicle(service))


def alive(vehicle: str, service: str) -> str:
    return _k(vehicle, "alive", check_vehicle(service))


def alive_all(vehicle: str) -> str:
    """Key expression matching every service's liveliness token of one vehicle."""
    return _k(vehicle, "alive", "*")


def status_all(vehicle: str) -> str:
    """Key expression matching every service's status queryable of one vehicle."""
    return _k(vehicle, "status", "*")


def vehicle_all(vehicle: str) -> str:
    """Key expression matching every key of one vehicle (``uuv/{v}/**``)."""
    return _k(vehicle, "**")


def fleet_all() -> str:
    """Key expression matching every key of every vehicle (``uuv/**``)."""
    return f"{ROOT}/**"
