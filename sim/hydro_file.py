"""The simulated vehicle's hydrodynamics file, ``[vehicle] hydro = FILE`` (pure: stdlib + numpy).

A TOML file with the parameter names of the estimator's thrust model
(services/estimator/models/ardusub_vectored.toml: ``[thrust] max, neutral, range, deadzone, valid``,
``[drag] k``) where they overlap, and the terms by which a real vehicle differs from it (added mass,
linear drag, a tether, thruster lag and efficiency); what each term does: sim/hydro.py, the file's
keys: docs/currents.md ("The vehicle file"). Every key is optional: the default is the nominal vehicle
(:data:`sim.hydro.NOMINAL`, SITL's numbers). An unknown table or key, or a bad value, raises
:class:`HydroFileError` in one line naming it.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from protocol.tomlfile import read_toml
from sim.hydro import NOMINAL, VECTORED_LINEAR, HydroParams

#: table -> key -> (HydroParams field, kind): kind "num" (a positive number unless noted), "pos0"
#: (>= 0), "any" (any finite), "vec3" (3 numbers >= 0), "pair" (2 increasing numbers), "eff" (one per
#: thruster in (0, 2]), "int"
KEYS: dict[str, dict[str, tuple[str, str]]] = {
    "thrust": {"max": ("thrust", "num"), "neutral": ("pwm_neutral", "int"), "range": ("pwm_range", "num"),
               "deadzone": ("deadzone", "pair"), "valid": ("pwm_valid", "pair"),
               "lag_s": ("thrust_lag", "pos0"), "efficiency": ("efficiency", "eff")},
    "drag": {"k": ("drag_quadratic", "vec3"), "cd": ("drag_cd", "vec3"), "linear": ("drag_linear", "vec3")},
    "body": {"weight": ("weight", "num"), "added_mass": ("added_mass", "vec3"),
             "buoyancy": ("buoyancy", "any"), "water_density": ("water_density", "num")},
    "tether": {"pull": ("tether_pull", "pos0"), "direction_deg": ("tether_direction_deg", "any"),
               "drag": ("tether_drag", "pos0")},
}
TOP = ("name",)


class HydroFileError(ValueError):
    """A vehicle hydrodynamics file that cannot be used; one line naming the file and key."""


def _number(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _value(where: str, kind: str, v: object) -> Any:
    x = float(v) if isinstance(v, (int, float)) and _number(v) else math.nan
    if kind in ("num", "pos0", "any"):
        if not (math.isfinite(x) and (kind == "any" or (x > 0.0 if kind == "num" else x >= 0.0))):
            need = {"num": "a number > 0", "pos0": "a number >= 0", "any": "a finite number"}[kind]
            raise HydroFileError(f"{where} must be {need}, got {v!r}")
        return x
    if kind == "int":
        if not (math.isfinite(x) and x == int(x) and 1000 <= x <= 2000):
            raise HydroFileError(f"{where} must be a PWM [us] in [1000, 2000], got {v!r}")
        return int(x)
    n = {"vec3": 3, "pair": 2, "eff": len(VECTORED_LINEAR)}[kind]
    if not isinstance(v, list) or len(v) != n or not all(_number(x) for x in v):
        raise HydroFileError(f"{where} must be a list of {n} numbers, got {v!r}")
    xs = [float(x) for x in v]
    if kind == "vec3" and any(x < 0.0 for x in xs):
        raise HydroFileError(f"{where} must be >= 0 per axis, got {v!r}")
    if kind == "pair":
        if not xs[0] <= xs[1]:
            raise HydroFileError(f"{where} must be [low, high] with low <= high, got {v!r}")
        return (int(xs[0]), int(xs[1]))
    if kind == "eff" and not all(0.0 < x <= 2.0 for x in xs):
        raise HydroFileError(f"{where} must be multipliers in (0, 2] (1: nominal), got {v!r}")
    return tuple(xs)


def hydro_from_dict(data: dict[str, Any], source: str = "hydro file") -> HydroParams:
    """The vehicle of a parsed file (module docstring); keys not given keep their nominal value."""
    changes: dict[str, Any] = {}
    for table, body in data.items():
        if table in TOP:
            if not isinstance(body, str):
                raise HydroFileError(f"{source}: name must be a string")
            changes["name"] = body
            continue
        if table not in KEYS:
            raise HydroFileError(f"{source}: [{table}]: unknown table (known: {', '.join(KEYS)}; and name)")
        if not isinstance(body, dict):
            raise HydroFileError(f"{source}: [{table}] must be a table")
        for key, v in body.items():
            if key not in KEYS[table]:
                known = ", ".join(KEYS[table])
                raise HydroFileError(f"{source}: [{table}] {key}: unknown key (known: {known})")
            name, kind = KEYS[table][key]
            changes[name] = _value(f"{source}: [{table}] {key}", kind, v)
    if "drag_quadratic" in changes and "drag_cd" in changes:
        raise HydroFileError(f"{source}: [drag] give k or cd, not both")
    changes.setdefault("name", Path(source).stem)
    return replace(NOMINAL, **changes)


def load_hydro(path: str | Path) -> HydroParams:
    """Read a vehicle hydrodynamics file."""
    p = Path(path)
    return hydro_from_dict(read_toml(p, HydroFileError, "[vehicle] hydro file"), str(p))
