"""Water current models of the simulator (pure: numpy + stdlib).

Built from a scenario's ``[current]`` table (``protocol.scenario.CurrentSpec``: ``model``,
``speed`` [m/s], ``direction_deg`` from +x towards +y, ``elevation_deg`` positive down, and the
model's own keys in ``params``). Every model answers ``current_at(position, t)`` with the true
current [m/s] at ``position`` [m] (map frame) and sim time ``t`` [s].

Models and their keys:

``uniform``
    The constant vector ``speed`` along (direction, elevation).
``tidal``  (time-varying)
    ``s(t) = speed * (1 + amplitude * sin(phi))`` and heading ``direction_deg + swing_deg * sin(phi)``
    with ``phi = 2 pi t / period_s + phase_deg``. Keys: ``period_s`` [s] (> 0, default 600),
    ``amplitude`` (fraction in [0, 1], default 0.5), ``swing_deg`` (default 0), ``phase_deg``
    (default 0).
``vortex``  (spatially varying, horizontal)
    A Rankine vortex around ``(center_x, center_y)`` [m]: tangential speed ``speed * r / radius``
    inside ``radius`` [m] and ``speed * radius / r`` outside; counter-clockwise seen from above
    with z down, i.e. turning from +x towards +y, for ``sense = 1`` (default), the other way for
    ``sense = -1``. Keys: ``center_x``, ``center_y`` (default 0), ``radius`` (> 0, default 5).
``shear``  (spatially varying)
    The uniform vector scaled by ``1 + rate * (p[axis] - ref)``: the speed changes by ``rate``
    [1/m] of ``speed`` per metre along ``axis`` (0 = x, 1 = y, 2 = z; default: the last axis).
    Keys: ``rate`` (default 0.05), ``axis``, ``ref`` [m] (default 0).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from protocol.frames import direction_vector as unit_vector

MODELS = ("uniform", "tidal", "vortex", "shear")


class CurrentError(ValueError):
    """A current specification that cannot be used; the message names the key."""


class CurrentField(Protocol):
    @property
    def ndim(self) -> int: ...

    def current_at(self, position: np.ndarray | tuple[float, ...], t: float) -> np.ndarray: ...


class SpecLike(Protocol):
    @property
    def model(self) -> str: ...
    @property
    def speed(self) -> float: ...
    @property
    def direction_deg(self) -> float: ...
    @property
    def elevation_deg(self) -> float: ...
    @property
    def params(self) -> Mapping[str, float]: ...


def direction_vector(ndim: int, direction_deg: float, elevation_deg: float = 0.0) -> np.ndarray:
    """:func:`protocol.frames.direction_vector` as an array."""
    return np.array(unit_vector(ndim, direction_deg, elevation_deg))


@dataclass(frozen=True, slots=True)
class Uniform:
    ndim: int
    vector: np.ndarray  # [m/s]

    def current_at(self, position: np.ndarray | tuple[float, ...], t: float) -> np.ndarray:
        return self.vector.copy()


@dataclass(frozen=True, slots=True)
class Tidal:
    ndim: int
    speed: float  # [m/s]
    direction_deg: float
    elevation_deg: float
    period_s: float  # [s]
    amplitude: float  # fraction of speed
    swing_deg: float
    phase_deg: float

    def current_at(self, position: np.ndarray | tuple[float, ...], t: float) -> np.ndarray:
        phi = 2.0 * math.pi * t / self.period_s + math.radians(self.phase_deg)
        s = self.speed * (1.0 + self.amplitude * math.sin(phi))
        heading = self.direction_deg + self.swing_deg * math.sin(phi)
        return s * direction_vector(self.ndim, heading, self.elevation_deg)


@dataclass(frozen=True, slots=True)
class Vortex:
    ndim: int
    speed: float  # [m/s] tangential speed at the core radius
    center: tuple[float, float]  # [m]
    radius: float  # [m]
    sense: float  # +1 from +x towards +y, -1 the other way

    def current_at(self, position: np.ndarray | tuple[float, ...], t: float) -> np.ndarray:
        p = np.asarray(position, dtype=float)
        dx, dy = p[0] - self.center[0], p[1] - self.center[1]
        r = math.hypot(dx, dy)
        out = np.zeros(self.ndim)
        if r == 0.0:
            return out
        vt = self.speed * (r / self.radius if r < self.radius else self.radius / r)
        out[0] = -self.sense * vt * dy / r
        out[1] = self.sense * vt * dx / r
        return out


@dataclass(frozen=True, slots=True)
class Shear:
    ndim: int
    vector: np.ndarray  # [m/s] at p[axis] == ref
    rate: float  # [1/m]
    axis: int
    ref: float  # [m]

    def current_at(self, position: np.ndarray | tuple[float, ...], t: float) -> np.ndarray:
        p = np.asarray(position, dtype=float)
        return self.vector * (1.0 + self.rate * (float(p[self.axis]) - self.ref))


_KEYS: dict[str, dict[str, float | None]] = {
    "uniform": {},
    "tidal": {"period_s": 600.0, "amplitude": 0.5, "swing_deg": 0.0, "phase_deg": 0.0},
    "vortex": {"center_x": 0.0, "center_y": 0.0, "radius": 5.0, "sense": 1.0},
    "shear": {"rate": 0.05, "axis": None, "ref": 0.0},
}


def _params(model: str, given: Mapping[str, float]) -> dict[str, float | None]:
    known = _KEYS[model]
    unknown = sorted(set(given) - set(known))
    if unknown:
        allowed = ", ".join(known) if known else "none"
        raise CurrentError(f"[current] model {model!r} has no key(s) {', '.join(unknown)}; "
                           f"its keys are: {allowed}")
    out = dict(known)
    for k, v in given.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise CurrentError(f"[current] {k} must be a finite number, got {v!r}")
        out[k] = float(v)
    return out


def make_current(spec: SpecLike, ndim: int) -> CurrentField:
    """The current model of ``spec`` for a ``ndim``-D map (docstring of this module)."""
    if ndim not in (2, 3):
        raise CurrentError(f"a current needs a 2D or 3D map, got {ndim}D")
    if spec.model not in MODELS:
        raise CurrentError(f"[current] model must be one of {', '.join(MODELS)}, got {spec.model!r}")
    if not (math.isfinite(spec.speed) and spec.speed >= 0.0):
        raise CurrentError(f"[current] speed must be a non-negative number [m/s], got {spec.speed}")
    p = _params(spec.model, spec.params)
    elev = spec.elevation_deg if ndim == 3 else 0.0
    vec = spec.speed * direction_vector(ndim, spec.direction_deg, elev)
    if spec.model == "uniform":
        return Uniform(ndim, vec)
    if spec.model == "tidal":
        period, amp = float(p["period_s"] or 0.0), float(p["amplitude"] or 0.0)
        if period <= 0.0:
            raise CurrentError(f"[current] period_s must be > 0 [s], got {period}")
        if not 0.0 <= amp <= 1.0:
            raise CurrentError(f"[current] amplitude is a fraction of speed in [0, 1], got {amp}")
        return Tidal(ndim, spec.speed, spec.direction_deg, elev, period, amp,
                     float(p["swing_deg"] or 0.0), float(p["phase_deg"] or 0.0))
    if spec.model == "vortex":
        radius, sense = float(p["radius"] or 0.0), float(p["sense"] or 0.0)
        if radius <= 0.0:
            raise CurrentError(f"[current] radius must be > 0 [m], got {radius}")
        if sense not in (1.0, -1.0):
            raise CurrentError(f"[current] sense must be 1 or -1, got {sense}")
        return Vortex(ndim, spec.speed, (float(p["center_x"] or 0.0), float(p["center_y"] or 0.0)),
                      radius, sense)
    axis_v = p["axis"]
    axis = ndim - 1 if axis_v is None else axis_v
    if axis not in range(ndim):
        raise CurrentError(f"[current] axis must be an integer in 0..{ndim - 1}, got {axis}")
    return Shear(ndim, vec, float(p["rate"] or 0.0), int(axis), float(p["ref"] or 0.0))
