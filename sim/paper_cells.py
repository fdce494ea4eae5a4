"""The closed-loop paper tables' cells (``python -m bench.paper_loop``), sans IO: a flight's plan and
true track in, one table cell out; and the table's text.

A flight is one goal from the paper's start to its destination, flown by the real stack (planner,
estimator, controller, the simulator). Its cell is computed from:

- ``planned``: the waypoints of the goal's first plan [m];
- ``track``: the simulator's ``Truth`` samples from the goal's acceptance to its end, as
  ``(t [s], position [m], water velocity [m/s] or None, collided)``;
- ``reached``: whether the planner announced ``goal_reached``; ``failure``: why not (or None);
- ``bounds``: the map's extent ``(lo, hi)`` [m] per axis (leaving it is a failure, as in ``sim.paper``).

Numbers of a cell:

- travelled length: the polyline through the true positions [m], thinned to points at least
  :data:`LENGTH_STEP` (0.1 m) apart (:func:`track_length`): ArduSub SITL's truth (SIM_STATE) is
  quantised to 1e-7 deg (1.1 cm north, 0.8 cm east here) and 1 cm of altitude, and at 20 Hz its
  3-4 cm steps through that grid made the raw polyline 2-3 % longer than the vehicle's path
  (docs/paper.md, "The travelled length");
- planned length: the first plan's polyline [m];
- largest true cross-track: the largest distance of a true position from the first plan [m];
- remaining: the distance from the last true position to the plan's end [m] (the goal ends within the
  arrival tolerance, 0.25 m, of it); travelled / planned and travelled / (planned - remaining);
- time: from the goal's acceptance to its arrival [s] (the last sample's time when it did not arrive);
- energy proxy: ``E = sum |v_w|^3 dt`` [m^3/s^2], ``v_w`` the true velocity through the water: the
  drag power of a hull with quadratic drag is proportional to ``|v_w|^3`` (per unit of
  ``rho C_d A / 2``), so ``E`` compares the propulsive work of two flights of one vehicle.

Marks as ``sim.paper``: the travelled length (4 decimals) when the vehicle arrived without collision,
``C`` arrived with a collision, ``F`` did not arrive, ``C&F`` both.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from services.geometry import closest_on_polyline

Vec = tuple[float, ...]
Sample = tuple[float, Vec, Vec | None, bool]  # (t, position, water velocity, collided)


@dataclass(frozen=True, slots=True, kw_only=True)
class Cell:
    """One flight's numbers (module docstring)."""

    planned: float  # [m]
    travelled: float  # [m]
    reached: bool
    collided: bool
    cross_track: float  # [m], nan without a plan or a track
    duration: float  # [s]
    energy: float  # [m^3/s^2], nan without water velocities
    remaining: float = math.nan  # [m] from the last true position to the plan's end
    failure: str | None = None

    @property
    def mark(self) -> str:
        if self.reached and not self.collided:
            return f"{self.travelled:.4f}"
        if self.reached:
            return "C"
        return "C&F" if self.collided else "F"

    @property
    def length_ratio(self) -> float:
        """travelled / planned (nan without a plan)."""
        return self.travelled / self.planned if self.planned > 0 else math.nan

    @property
    def flown_ratio(self) -> float:
        """travelled / (planned - remaining): the part of the plan the vehicle had to fly, since the
        goal ends within the arrival tolerance of the plan's end (nan without a plan)."""
        flown = self.planned - (0.0 if math.isnan(self.remaining) else self.remaining)
        return self.travelled / flown if flown > 0 else math.nan

    def as_dict(self) -> dict[str, object]:
        return {"mark": self.mark, "planned": self.planned, "travelled": self.travelled,
                "remaining": self.remaining,
                "reached": self.reached, "collided": self.collided, "cross_track": self.cross_track,
                "time": self.duration, "energy": self.energy, "failure": self.failure}


#: [m] the least spacing of the true positions the travelled length is measured through
LENGTH_STEP = 0.1


def polyline_length(points: Sequence[Sequence[float]]) -> float:
    return sum(math.dist(a, b) for a, b in zip(points, points[1:], strict=False))


def track_length(points: Sequence[Sequence[float]], step: float = LENGTH_STEP) -> float:
    """The length [m] of the polyline through ``points`` kept at least ``step`` [m] apart (each
    point is kept when it lies ``step`` or more from the last one kept; the last point always is): a
    position quantised to a grid of ~1 cm, sampled every few centimetres, adds its rounding to every
    step of the raw polyline; 0.1 m chords leave ~0.1 % of it and cut a 0.5 m radius turn by 0.2 %."""
    if not points:
        return 0.0
    total, last = 0.0, points[0]
    for p in points[1:]:
        d = math.dist(last, p)
        if d >= step:
            total, last = total + d, p
    return total + math.dist(last, points[-1])


def outside(position: Sequence[float], bounds: Sequence[tuple[float, float]]) -> bool:
    """Whether ``position`` lies outside the map's extent ``bounds`` (per axis ``(lo, hi)`` [m])."""
    return any(not lo <= p <= hi for p, (lo, hi) in zip(position, bounds, strict=False))


def cell(planned: Sequence[Sequence[float]], track: Sequence[Sample], *, reached: bool,
         t_accepted: float, t_end: float | None = None, failure: str | None = None,
         bounds: Sequence[tuple[float, float]] | None = None) -> Cell:
    """The cell of one flight (module docstring); ``t_end`` the arrival's time (None: the last sample's)."""
    positions = [s[1] for s in track]
    collided = any(s[3] for s in track)
    if bounds is not None and any(outside(p, bounds) for p in positions):
        reached, failure = False, failure or "left the map"
    xt = max((closest_on_polyline(p, planned)[0] for p in positions), default=math.nan) \
        if len(planned) >= 2 else math.nan
    energy, have_water = 0.0, False
    for a, b in zip(track, track[1:], strict=False):
        w = b[2] if b[2] is not None else a[2]
        if w is None:
            continue
        have_water = True
        energy += math.sqrt(sum(x * x for x in w)) ** 3 * (b[0] - a[0])
    end = t_end if t_end is not None else (track[-1][0] if track else t_accepted)
    return Cell(planned=polyline_length(planned), travelled=track_length(positions), reached=reached,
                collided=collided, cross_track=xt, duration=end - t_accepted,
                energy=energy if have_water else math.nan,
                remaining=math.dist(positions[-1], planned[-1]) if positions and planned else math.nan,
                failure=None if reached else failure)


def format_table(title: str, columns: Sequence[str], rows: dict[str, Sequence[Cell | None]]) -> str:
    """The paper's table shape, one block of lines per row: the marks, then each number.

    ``rows`` maps a row's name (``CBNNP``, ``BNNP``, ...) to its cells, one per column (None: not run)."""
    width = max(9, *(len(c) for c in columns))
    name_w = max(12, *(len(n) + 2 for n in rows))

    def line(label: str, values: Sequence[str]) -> str:
        return f"{label:{name_w}}" + "".join(f"{v:>{width + 1}}" for v in values)

    fields = (
        ("planned m", lambda c: f"{c.planned:.3f}"),
        ("xt max m", lambda c: f"{c.cross_track:.3f}"),
        ("len/plan", lambda c: f"{c.length_ratio:.4f}"),
        ("len/flown", lambda c: f"{c.flown_ratio:.4f}"),
        ("time s", lambda c: f"{c.duration:.1f}"),
        ("E m3/s2", lambda c: f"{c.energy:.2f}"),
    )
    lines = [title, line("", columns)]
    for name, cells in rows.items():
        lines.append(line(name, ["-" if c is None else c.mark for c in cells]))
        for label, fmt in fields:
            lines.append(line(f"  {label}", ["-" if c is None else fmt(c) for c in cells]))
    return "\n".join(lines)


def targets(rows: dict[str, Sequence[Cell | None]], *, max_length_ratio: float = 1.02,
            max_cross_track: float = 0.2) -> list[str]:
    """The CBNNP row against the targets: every column reached without collision, travelled within
    ``max_length_ratio`` of planned, true cross-track <= ``max_cross_track`` [m]; one line each."""
    cb = [c for c in rows.get("CBNNP", ()) if c is not None]
    if not cb:
        return ["no CBNNP cell run"]
    arrived = sum(c.reached and not c.collided for c in cb)
    worst_ratio = max(abs(c.length_ratio - 1.0) for c in cb)
    worst_flown = max(abs(c.flown_ratio - 1.0) for c in cb)
    worst_xt = max(c.cross_track for c in cb)
    def verdict(ok: bool) -> str:
        return "met" if ok else "MISSED"
    return [
        f"CBNNP arrived without collision in {arrived} of {len(cb)} columns: {verdict(arrived == len(cb))}",
        f"CBNNP travelled / planned off 1 by at most {100 * worst_ratio:.1f} % (target "
        f"{100 * (max_length_ratio - 1):g} %): {verdict(worst_ratio <= max_length_ratio - 1.0)}; "
        f"travelled / (planned - remaining) by {100 * worst_flown:.1f} %: "
        f"{verdict(worst_flown <= max_length_ratio - 1.0)}",
        f"CBNNP largest true cross-track {worst_xt:.3f} m (target <= {max_cross_track:g} m): "
        f"{verdict(worst_xt <= max_cross_track)}",
    ]
