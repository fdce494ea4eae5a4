"""Scenario files (docs/ICD.md, "Scenario files (TOML)"), read by the simulator and deploy.launch.

A scenario names the map, the vehicle, the water current, the controller settings and,
optionally, a goal. Positions (``[vehicle] start``, ``[goal] position``) are metres in the
vehicle's local NED frame; map obstacles given inline are cells. ``[map] origin`` places cell
(0, 0(, 0)) in the local frame (default all 0), or ``[map] origin_geo`` on the Earth (then the
local position follows from the vehicle's EKF origin; in simulation that is ``[sim] origin``).
Every problem raises :class:`ScenarioError` naming the table and key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from protocol.frames import direction_vector, map_origin_local
from protocol.messages import DEFAULT_VELOCITY_SEMANTICS, VELOCITY_SEMANTICS, VelocitySemantics
from protocol.tomlfile import read_toml

CURRENT_MODELS = ("uniform", "tidal", "vortex", "shear", "gauss_markov", "stratified", "grid", "double_gyre",
                  "harmonic")
SIM_ORIGIN = (47.0, 8.0)  # [deg] default [sim] origin: the simulated vehicle's EKF origin
#: The keys of each table (docs/ICD.md, "Scenario files"); any other table or key is refused.
TABLES: dict[str, tuple[str, ...]] = {
    "map": ("file", "size", "obstacles", "cell_size", "origin", "origin_geo"),
    "vehicle": ("start", "speed", "max_speed", "time_constant", "velocity_semantics", "hydro", "radius"),
    "planner": ("clearance",),
    "current": ("model", "speed", "direction_deg", "elevation_deg"),  # and the model's own, below
    "controller": ("compensation",),
    "sim": ("depth", "origin", "water_density", "ekf_delay_s", "seed", "dvl_rate_hz", "dvl_noise",
            "dvl_lock_loss", "dvl_port", "dvl_ping_hz", "dvl_water_tracking", "seafloor_depth",
            "dvl_link_cut"),
    "goal": ("position",),
}
#: ``[current]`` keys of each model (their meaning and defaults: sim/currents.py).
CURRENT_PARAMS: dict[str, tuple[str, ...]] = {
    "uniform": (),
    "tidal": ("period_s", "amplitude", "swing_deg", "phase_deg"),
    "vortex": ("center_x", "center_y", "radius", "sense"),
    "shear": ("rate", "axis", "ref"),
    "gauss_markov": ("sigma", "tau_s", "sigma_vertical", "seed", "dt_s"),
    "stratified": ("layers",),
    "grid": ("file", "time_offset_s", "scale"),
    "double_gyre": ("A", "epsilon", "omega", "x0", "y0", "length_x", "length_y"),
    "harmonic": ("m2_amplitude", "m2_phase_deg", "s2_amplitude", "s2_phase_deg", "k1_amplitude",
                 "k1_phase_deg"),
}


class ScenarioError(ValueError):
    """A scenario file that cannot be used; the message says where and why."""


@dataclass(frozen=True, slots=True, kw_only=True)
class CurrentSpec:
    """The ``[current]`` table: a model name and its parameters.

    ``speed`` [m/s]; ``direction_deg`` from +x towards +y; ``elevation_deg`` (3D) positive
    towards +z (down). Model-specific keys are kept in ``params`` (see sim.currents): numbers, but
    ``layers`` (stratified) is a list of rows and ``file`` (grid) a path, resolved against the
    scenario's folder.
    """

    model: str = "uniform"
    speed: float = 0.0
    direction_deg: float = 0.0
    elevation_deg: float = 0.0
    params: dict[str, Any] = field(default_factory=dict)

    def vector(self, ndim: int) -> tuple[float, ...]:
        """The nominal (t = 0) current vector [m/s] for a 2D or 3D map."""
        return tuple(self.speed * c for c in direction_vector(ndim, self.direction_deg, self.elevation_deg))


@dataclass(frozen=True, slots=True, kw_only=True)
class Scenario:
    path: Path | None
    map_file: Path | None
    size: tuple[int, ...] | None
    obstacles: tuple[tuple[int, ...], ...]
    cell_size: float  # [m]
    start: tuple[float, ...]  # [m]
    speed: float  # desired speed over ground |v_d| [m/s]
    max_speed: float  # top speed through the water [m/s]
    time_constant: float  # [s] first-order velocity response of the vehicle
    current: CurrentSpec
    compensation: bool
    goal: tuple[float, ...] | None
    name: str
    raw: dict[str, Any] = field(default_factory=dict, repr=False)
    #: [m] local NED position of cell (0, 0(, 0)); for a georeferenced map, resolved against the
    #: simulated vehicle's EKF origin ``sim_origin`` (a real vehicle reports its own: message Origin)
    origin: tuple[float, ...] = ()
    #: ``[map] origin_geo``: (lat, lon[, depth]) [deg, deg, m] of cell (0, 0(, 0)), or None
    origin_geo: tuple[float, ...] | None = None
    sim_origin: tuple[float, float] = SIM_ORIGIN  # [deg] ``[sim] origin``
    #: ``[vehicle] velocity_semantics``: how the simulated vehicle reads a velocity setpoint,
    #: ``over_ground`` (default): ArduSub GUIDED's over-ground target, tracked by its PI loop on the
    #: vectored SITL body (sim.autopilot + sim.hydro); ``water_relative``: a velocity through the
    #: water, first-order response (the paper's idealised vehicle, sim.physics)
    velocity_semantics: VelocitySemantics = DEFAULT_VELOCITY_SEMANTICS
    #: ``[vehicle] hydro``: the simulated vehicle's hydrodynamics file (sim.hydro_file), None: nominal
    hydro: Path | None = None
    #: ``[vehicle] radius`` [m]: the hull's circumscribed radius (the simulator's collision rule, the
    #: planner's inflation; 0: a point vehicle, the paper's); ``[planner] clearance`` [m]: the margin the
    #: planner keeps beyond it (docs/planner.md, "The vehicle's size")
    radius: float = 0.0
    clearance: float = 0.0

    def __post_init__(self) -> None:
        if not self.origin:
            object.__setattr__(self, "origin", (0.0,) * len(self.start))

    @property
    def ndim(self) -> int:
        return len(self.start)

    def to_cell(self, position: tuple[float, ...]) -> tuple[int, ...]:
        """The map cell holding local ``position`` [m] (the cell whose centre is nearest; a half
        rounds up). It may lie outside the map."""
        return tuple(int(math.floor((p - o) / self.cell_size + 0.5))
                     for p, o in zip(position, self.origin, strict=True))

    def cell_centre(self, cell: tuple[int, ...]) -> tuple[float, ...]:
        """The local position [m] of ``cell``'s centre: ``cell * cell_size + origin``."""
        return tuple(c * self.cell_size + o for c, o in zip(cell, self.origin, strict=True))

    def occupancy(self) -> np.ndarray:
        """The map as a bool array ``occ[x, y(, z)]`` (True = obstacle)."""
        if self.map_file is not None:
            from protocol.mapfile import load_map

            occ = load_map(self.map_file)
        else:
            assert self.size is not None
            occ = np.zeros(self.size, dtype=bool)
            for cell in self.obstacles:
                occ[cell] = True
        if occ.ndim != self.ndim:
            raise ScenarioError(
                f"[vehicle] start has {self.ndim} coordinates but the map is {occ.ndim}D"
            )
        return occ


def _num(table: str, d: dict[str, Any], key: str, default: float | None = None, *,
         lo: float = -math.inf, hi: float = math.inf) -> float:
    if key not in d:
        if default is None:
            raise ScenarioError(f"[{table}] needs '{key}'")
        return default
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ScenarioError(f"[{table}] {key} must be a finite number, got {v!r}")
    if not lo <= v <= hi:
        raise ScenarioError(f"[{table}] {key} must lie in [{lo:g}, {hi:g}], got {v:g}")
    return float(v)


def _vec(table: str, d: dict[str, Any], key: str, dims: tuple[int, ...] = (2, 3)) -> tuple[float, ...]:
    v = d.get(key)
    if not isinstance(v, list) or len(v) not in dims or not all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v
    ):
        raise ScenarioError(f"[{table}] {key} must be a list of {' or '.join(map(str, dims))} numbers")
    return tuple(float(x) for x in v)


def _path(table: str, d: dict[str, Any], key: str, base: Path | None) -> Path:
    v = d[key]
    if not isinstance(v, str) or not v:
        raise ScenarioError(f"[{table}] {key} must be a path string")
    p = Path(v)
    return base / p if not p.is_absolute() and base is not None else p


def _check_keys(data: dict[str, Any], path: Path | None) -> None:
    """Refuse a table or key the scenario format does not have (a typo would be ignored silently),
    in one line naming the file, the table and the key."""
    where = f"{path}: " if path is not None else ""
    for table, d in data.items():
        if table not in TABLES:
            raise ScenarioError(f"{where}[{table}]: unknown table (known: {', '.join(TABLES)})")
        if not isinstance(d, dict):
            continue  # reported by the table's own check
        known = TABLES[table]
        model = d.get("model", "uniform") if table == "current" else None
        if isinstance(model, str):
            known += CURRENT_PARAMS.get(model, ())
        for key in d:
            if key not in known:
                of = f" of model {model!r}" if model in CURRENT_PARAMS else ""
                raise ScenarioError(f"{where}[{table}] {key}: unknown key{of} (known: {', '.join(known)})")


def parse_scenario(data: dict[str, Any], *, base: Path | None = None, name: str = "scenario",
                   path: Path | None = None) -> Scenario:
    """Build a Scenario from a parsed TOML document; relative map paths resolve against
    ``base`` (the scenario file's folder). An unknown table or key is refused, naming ``path``."""
    _check_keys(data, path)
    for t in ("map", "vehicle"):
        if not isinstance(data.get(t), dict):
            raise ScenarioError(f"scenario needs a [{t}] table")
    m, veh = data["map"], data["vehicle"]
    cur = data.get("current", {}) or {}
    ctl = data.get("controller", {}) or {}
    goal_t = data.get("goal")
    pl = data.get("planner", {}) or {}
    if not isinstance(pl, dict):
        raise ScenarioError("[planner] must be a table")
    map_file = size = None
    obstacles: tuple[tuple[int, ...], ...] = ()
    if "file" in m:
        if not isinstance(m["file"], str) or not m["file"]:
            raise ScenarioError("[map] file must be a path string")
        map_file = Path(m["file"])
        if not map_file.is_absolute() and base is not None:
            map_file = base / map_file
    elif "size" in m:
        s = m["size"]
        if not isinstance(s, list) or len(s) not in (2, 3) or not all(
            isinstance(x, int) and not isinstance(x, bool) and 1 <= x <= 10_000 for x in s
        ):
            raise ScenarioError("[map] size must be a list of 2 or 3 positive integers")
        size = tuple(s)
        obs = m.get("obstacles", [])
        if not isinstance(obs, list):
            raise ScenarioError("[map] obstacles must be a list of cells")
        cells = []
        for i, c in enumerate(obs):
            if not isinstance(c, list) or len(c) != len(size) or not all(
                isinstance(x, int) and not isinstance(x, bool) and 0 <= x < n
                for x, n in zip(c, size, strict=True)
            ):
                raise ScenarioError(f"[map] obstacles[{i}] must be a cell inside size {list(size)}")
            cells.append(tuple(c))
        obstacles = tuple(cells)
    else:
        raise ScenarioError("[map] needs 'file' or 'size'")
    start = _vec("vehicle", veh, "start")
    model = cur.get("model", "uniform")
    if model not in CURRENT_MODELS:
        raise ScenarioError(f"[current] model must be one of {', '.join(CURRENT_MODELS)}, got {model!r}")
    known = {"model", "speed", "direction_deg", "elevation_deg"}
    params: dict[str, Any] = {}
    for k in cur:
        if k == "layers":  # rows checked by sim.current_models.stratified
            if not isinstance(cur[k], list):
                raise ScenarioError("[current] layers must be a list of [depth, north, east(, down)] rows")
            params[k] = cur[k]
        elif k == "file":
            params[k] = str(_path("current", cur, k, base))
        elif k not in known:
            params[k] = _num("current", cur, k)
    semantics = veh.get("velocity_semantics", DEFAULT_VELOCITY_SEMANTICS)
    if semantics not in VELOCITY_SEMANTICS:
        raise ScenarioError(f"[vehicle] velocity_semantics must be one of {', '.join(VELOCITY_SEMANTICS)}, "
                            f"got {semantics!r}")
    comp = ctl.get("compensation", True)
    if not isinstance(comp, bool):
        raise ScenarioError("[controller] compensation must be true or false")
    goal = None
    if goal_t is not None:
        if not isinstance(goal_t, dict):
            raise ScenarioError("[goal] must be a table with 'position'")
        goal = _vec("goal", goal_t, "position", (len(start),))
    sim_t = data.get("sim", {}) or {}
    sim_origin = SIM_ORIGIN
    if isinstance(sim_t, dict) and "origin" in sim_t:
        so = _vec("sim", sim_t, "origin", (2,))
        if not (-89.0 <= so[0] <= 89.0 and -180.0 <= so[1] <= 180.0):
            raise ScenarioError("[sim] origin must be [latitude, longitude] in degrees")
        sim_origin = (so[0], so[1])
    origin: tuple[float, ...] = (0.0,) * len(start)
    origin_geo = None
    if "origin" in m and "origin_geo" in m:
        raise ScenarioError("[map] give either 'origin' (local metres) or 'origin_geo' (degrees), not both")
    if "origin" in m:
        origin = _vec("map", m, "origin", (len(start),))
    elif "origin_geo" in m:
        origin_geo = _vec("map", m, "origin_geo", (2, 3) if len(start) == 3 else (2,))
        if not (-89.0 <= origin_geo[0] <= 89.0 and -180.0 <= origin_geo[1] <= 180.0):
            raise ScenarioError("[map] origin_geo must be [latitude, longitude(, depth)] in degrees "
                                "(latitude within +-89) and metres")
        origin = map_origin_local(origin_geo, len(start), sim_origin[0], sim_origin[1])
    return Scenario(
        path=path,
        map_file=map_file,
        size=size,
        obstacles=obstacles,
        cell_size=_num("map", m, "cell_size", 1.0, lo=1e-3, hi=1e3),
        start=start,
        speed=_num("vehicle", veh, "speed", 1.0, lo=1e-3, hi=20.0),
        max_speed=_num("vehicle", veh, "max_speed", 2.0, lo=1e-3, hi=20.0),
        time_constant=_num("vehicle", veh, "time_constant", 0.5, lo=0.0, hi=60.0),
        current=CurrentSpec(
            model=model,
            speed=_num("current", cur, "speed", 0.0, lo=0.0, hi=10.0),
            direction_deg=_num("current", cur, "direction_deg", 0.0),
            elevation_deg=_num("current", cur, "elevation_deg", 0.0, lo=-90.0, hi=90.0),
            params=params,
        ),
        compensation=comp,
        goal=goal,
        name=name,
        raw=data,
        origin=origin,
        origin_geo=origin_geo,
        sim_origin=sim_origin,
        velocity_semantics=VelocitySemantics(semantics),
        hydro=_path("vehicle", veh, "hydro", base) if "hydro" in veh else None,
        radius=_num("vehicle", veh, "radius", 0.0, lo=0.0, hi=100.0),
        clearance=_num("planner", pl, "clearance", 0.0, lo=0.0, hi=100.0),
    )


SIM_DEPTH = 2.0  # [m] default ``[sim] depth``


def sim_depth(sc: Scenario) -> float:
    """``[sim] depth`` [m]: the depth a 2D scenario's vehicle flies at (the simulator's vehicle, and
    ArduSub SITL's through the controller's ``--depth``), in [0, 11000]; :data:`SIM_DEPTH` when absent."""
    t = sc.raw.get("sim")
    depth = t.get("depth", SIM_DEPTH) if isinstance(t, dict) else SIM_DEPTH
    if isinstance(depth, bool) or not isinstance(depth, (int, float)) or not 0.0 <= depth <= 11000.0:
        raise ScenarioError(f"[sim] depth must be a number of metres in [0, 11000], got {depth!r}")
    return float(depth)


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario TOML file."""
    p = Path(path)
    data = read_toml(p, ScenarioError, "scenario file")
    return parse_scenario(data, base=p.parent, name=p.stem, path=p.resolve())
