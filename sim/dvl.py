"""The simulated Water Linked DVL A50: its four beams against the map's seafloor and obstacles,
bottom and water tracking, the A50's altitude range and ping rates, velocity noise and figure of
merit, dead reckoning, and its answers to commands. Pure: numpy and the standard library, no
clock, no IO; time is an argument. What it models and from which figures: docs/dvl.md,
"The simulated DVL"; its TCP side is :mod:`sim.dvl_server`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from protocol import dvl as wl
from sim.physics import ObstacleMap

Array = NDArray[np.float64]

#: A50 range modes (Water Linked, "Range mode"): (lower altitude [m], upper altitude [m], ping rate [Hz])
RANGE_MODES: tuple[tuple[float, float, float], ...] = (
    (0.05, 0.6, 15.0), (0.3, 3.0, 10.0), (1.5, 14.0, 5.5), (7.7, 36.0, 7.5), (15.0, 50.0, 3.0))
WATER_LAYER = (1.5, 4.5)  # [m] below the DVL: the water-track layer
WATER_TRACK_HZ = 2.0  # [Hz] the A50's water-track rate
SEARCH_HZ = 1.0  # [Hz] reports while searching for bottom lock (velocity_valid false)
DEAD_RECKONING_HZ = 5.0  # [Hz] position_local reports
MAX_WATER_SPEED = 7.5  # [m/s] water-track limit
INVALID_FOM = 2.707  # [m/s] the figure of merit an A50 reports without lock
VERSION = "2.7.1 (simulated)"


class DvlInput(NamedTuple):
    """The vehicle at ``t`` [s] as the DVL sees it: ``position`` NED [m] (3), ``ground_velocity``
    and ``water_velocity`` NED [m/s] (3), ``yaw`` [rad] (a level vehicle)."""

    t: float
    position: Array
    ground_velocity: Array
    water_velocity: Array
    yaw: float


@dataclass(frozen=True, slots=True)
class DvlConfig:
    """``beam_angle_deg`` from vertical (A50: 22.5); single-ping noise 1-sigma per axis
    ``noise_floor`` + ``noise_share`` x speed [m/s] (bottom track) and ``water_noise`` [m/s]
    (water track); ``ping_hz`` 0: by range mode (A50's rate for the altitude), else fixed in
    [2, 15]; an obstacle echo nearer than ``obstacle_min_range`` [m] (slant) spoils that beam;
    ``lock_loss`` sim-time windows [(start, end)] [s] without any lock (``[sim] dvl_lock_loss``);
    ``link_cut`` sim-time windows in which the TCP side (sim.dvl_server) closes every connection and
    refuses new ones (``[sim] dvl_link_cut``)."""

    beam_angle_deg: float = 22.5
    noise_floor: float = 0.001
    noise_share: float = 0.005
    water_noise: float = 0.01
    ping_hz: float = 0.0
    obstacle_min_range: float = 0.3
    lock_loss: tuple[tuple[float, float], ...] = ()
    link_cut: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if not (self.ping_hz == 0.0 or 2.0 <= self.ping_hz <= 15.0):
            raise ValueError(f"ping_hz must be 0 (by altitude) or in [2, 15] Hz, got {self.ping_hz!r}")
        if not 0.0 < self.beam_angle_deg < 60.0:
            raise ValueError(f"beam_angle_deg must lie in (0, 60), got {self.beam_angle_deg!r}")
        for name in ("noise_floor", "noise_share", "water_noise", "obstacle_min_range"):
            x = getattr(self, name)
            if not (math.isfinite(x) and x >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {x!r}")


@dataclass(slots=True)
class Seabed:
    """What the beams can hit: the map ``grid`` (2D: obstacles are columns through the whole water
    depth; 3D: cells, and below the lowest layer the seafloor) and ``floor`` [m] the seafloor's
    depth (NED z; ``[sim] seafloor_depth``, or a 3D map's lowest free layer's bottom)."""

    grid: ObstacleMap
    floor: float

    @classmethod
    def of(cls, grid: ObstacleMap, seafloor_depth: float | None) -> Seabed:
        if grid.ndim == 3:
            bottom = float(grid.origin[2] + (grid.shape[2] - 0.5) * grid.cell_size)
            floor = bottom if seafloor_depth is None else min(bottom, seafloor_depth)
        else:
            floor = 10.0 if seafloor_depth is None else seafloor_depth
        return cls(grid, floor)

    def echo(self, p: Array, d: Array, max_range: float) -> tuple[float, bool]:
        """Slant range [m] along unit direction ``d`` from ``p`` (NED) to the first echo, and
        whether it is the seafloor (else an obstacle); ``(inf, False)`` beyond ``max_range``."""
        return self.echoes(p, d[None, :], max_range)[0]

    def echoes(self, p: Array, dirs: Array, max_range: float) -> list[tuple[float, bool]]:
        """:meth:`echo` for each row of ``dirs`` (k x 3), marched together in steps of at most
        5 cm (a quarter cell)."""
        dz = dirs[:, 2]
        t_floor = np.where(dz > 1e-9, (self.floor - p[2]) / np.maximum(dz, 1e-9), np.inf)
        t_end = np.minimum(t_floor, max_range)
        step = min(0.05, self.grid.cell_size / 4.0)
        top = float(np.max(t_end)) if np.all(np.isfinite(t_end)) else max_range
        n = min(int(max(top, 0.0) / step) + 1, 4000)
        ts = np.linspace(0.0, top, n + 1)[1:]
        pts = p[None, None, :] + ts[None, :, None] * dirs[:, None, :]  # beams x samples x 3
        g = self.grid
        k = g.ndim
        cells = np.floor((pts[..., :k] - g.origin) / g.cell_size + 0.5).astype(np.int64)
        outside = np.any((cells < 0) | (cells >= np.asarray(g.shape)), axis=2)
        blocked = outside.copy()
        inside = ~outside
        if inside.any():
            c = cells[inside]
            blocked[inside] = g.occ[tuple(c[:, i] for i in range(k))]
        blocked &= ts[None, :] <= t_end[:, None]
        out: list[tuple[float, bool]] = []
        for b in range(dirs.shape[0]):
            if t_floor[b] <= 0.0:
                out.append((0.0, True))
                continue
            hits = np.flatnonzero(blocked[b])
            if hits.size:
                h = int(hits[0])
                below = k == 3 and bool(outside[b, h]) and int(cells[b, h, 2]) >= g.shape[2]
                out.append((float(ts[h]), below))  # below the lowest layer: the seafloor
            elif t_floor[b] <= max_range:
                out.append((float(t_floor[b]), True))
            else:
                out.append((math.inf, False))
        return out


def in_windows(windows: tuple[tuple[float, float], ...], t: float) -> bool:
    """``t`` lies in one of the [start, end) ``windows``."""
    return any(a <= t < b for a, b in windows)


def beam_directions(angle_deg: float) -> Array:
    """Unit vectors (4 x 3) of the four beams in the DVL frame (x forward, y right, z down),
    ``angle_deg`` from vertical, at azimuths 45, 135, 225 and 315 deg (a Janus X)."""
    a = math.radians(angle_deg)
    az = np.radians([45.0, 135.0, 225.0, 315.0])
    return np.stack([math.sin(a) * np.cos(az), math.sin(a) * np.sin(az), np.full(4, math.cos(a))], axis=1)


def _yaw_rotation(yaw: float) -> Array:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def search_range(range_mode: str) -> tuple[float, float]:
    """[m] the altitudes at which ``range_mode`` (``auto``, ``=N``, ``a<=b``) looks for bottom lock."""
    if range_mode.startswith("="):
        lo, hi, _ = RANGE_MODES[int(range_mode[1:])]
        return lo, hi
    a, sep, b = range_mode.partition("<=")
    if sep:
        return RANGE_MODES[int(a)][0], RANGE_MODES[int(b)][1]
    return wl.ALTITUDE_RANGE


def range_mode_rate(altitude: float) -> float:
    """The A50's ping rate [Hz] at ``altitude`` [m]: that of the first range mode holding it."""
    for lo, hi, hz in RANGE_MODES:
        if lo <= altitude <= hi:
            return hz
    return SEARCH_HZ


@dataclass(slots=True)
class SimDvl:
    """One simulated A50: :meth:`ping` when :meth:`due`, :meth:`dead_reckoning` at 5 Hz, and
    :meth:`handle` for commands. ``seed`` makes its noise repeatable."""

    seabed: Seabed
    cfg: DvlConfig = field(default_factory=DvlConfig)
    seed: int = 0
    water_tracking: bool = False
    range_mode: str = "auto"
    acoustic_enabled: bool = True
    dark_mode_enabled: bool = False
    speed_of_sound: float = 1500.0
    mounting_rotation_offset: float = 0.0
    periodic_cycling_enabled: bool = True
    pings: int = 0
    locked: bool = False
    next_ping: float = 0.0
    next_dr: float = 0.0
    last_report: float | None = None
    altitude: float = -1.0
    dr_position: Array = field(default_factory=lambda: np.zeros(3))
    dr_std: float = 0.0
    dr_yaw0: float | None = None
    triggers: int = 0
    rng: np.random.Generator = field(init=False)
    beams: Array = field(init=False)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        self.beams = beam_directions(self.cfg.beam_angle_deg)

    # ----------------------------------------------------------------- timing
    def rate(self) -> float:
        """[Hz] the ping rate now."""
        if self.water_tracking:
            return WATER_TRACK_HZ
        if self.cfg.ping_hz > 0.0:
            return self.cfg.ping_hz
        if self.range_mode.startswith("=") and self.locked:
            return RANGE_MODES[int(self.range_mode[1:])][2]
        return range_mode_rate(self.altitude) if self.locked else SEARCH_HZ

    def due(self, t: float) -> bool:
        return (self.acoustic_enabled or self.triggers > 0) and t >= self.next_ping

    def _lock_lost(self, t: float) -> bool:
        return in_windows(self.cfg.lock_loss, t)

    def link_cut(self, t: float) -> bool:
        """The TCP link is cut at ``t`` [s] (``[sim] dvl_link_cut``)."""
        return in_windows(self.cfg.link_cut, t)

    # ----------------------------------------------------------------- measurement
    def ping(self, x: DvlInput, unix_us: int) -> wl.VelocityReport:
        """One ping at ``x.t`` [s] (``unix_us`` its UNIX time [us]): the velocity report."""
        if not self.acoustic_enabled:
            self.triggers = max(0, self.triggers - 1)
        self.pings += 1
        rot = _yaw_rotation(x.yaw)
        p = np.asarray(x.position, dtype=float)
        dirs = self.beams @ rot.T  # beams in NED
        cos_a = math.cos(math.radians(self.cfg.beam_angle_deg))
        max_range = wl.ALTITUDE_RANGE[1] / cos_a
        lost = self._lock_lost(x.t)
        ranges: list[float] = []
        ok: list[bool] = []
        for r, floor in self.seabed.echoes(p, dirs, max_range):
            good = (not lost and math.isfinite(r) and r * cos_a >= wl.ALTITUDE_RANGE[0]
                    and (floor or r >= self.cfg.obstacle_min_range))
            ranges.append(r)
            ok.append(good)
        alts = [r * cos_a for r, g in zip(ranges, ok, strict=True) if g]
        altitude = float(np.mean(alts)) if alts else -1.0
        v_ground = rot.T @ np.asarray(x.ground_velocity, dtype=float)
        v_water = rot.T @ np.asarray(x.water_velocity, dtype=float)
        if self.water_tracking:
            floor_r = self.seabed.floor - p[2]
            valid = (not lost and floor_r > WATER_LAYER[0]
                     and float(np.linalg.norm(v_water)) <= MAX_WATER_SPEED)
            # with the bottom inside the layer the echo mixes in the bottom (Water Linked, "Water tracking")
            w = min(1.0, max(0.0, (WATER_LAYER[1] - floor_r) / (WATER_LAYER[1] - WATER_LAYER[0])))
            v_true = (1.0 - w) * v_water + w * v_ground
            sigma = self.cfg.water_noise
        else:
            lo, hi = search_range(self.range_mode)  # auto: the A50's 0.05-50 m
            valid = sum(ok) >= 3 and lo <= altitude <= hi
            v_true = v_ground
            sigma = self.cfg.noise_floor + self.cfg.noise_share * float(np.linalg.norm(v_ground))
        self.locked = valid
        self.altitude = altitude if valid or self.water_tracking else -1.0
        dt_ms = 0.0 if self.last_report is None else (x.t - self.last_report) * 1000.0
        self.last_report = x.t
        self.next_ping = x.t + 1.0 / self.rate()
        if valid:
            v = v_true + self.rng.normal(0.0, sigma, 3)
            fom = sigma
            cov = sigma * sigma
            self._integrate(v, x.yaw, dt_ms / 1000.0, fom)
        else:
            v, fom, cov = np.zeros(3), INVALID_FOM, INVALID_FOM ** 2
        beams = []
        for i, (d_body, r, g) in enumerate(zip(self.beams, ranges, ok, strict=True)):
            bv = float(d_body @ v_true + self.rng.normal(0.0, sigma)) if g else 0.0
            dist = r if g else -1.0
            rssi = -20.0 - 20.0 * math.log10(max(r, 0.05)) if g else -110.0
            beams.append(wl.Transducer(id=i, velocity=bv, distance=dist, rssi=rssi,
                                       nsd=-95.0 + float(self.rng.normal(0.0, 1.0)), beam_valid=g))
        c = ((cov, 0.0, 0.0), (0.0, cov, 0.0), (0.0, 0.0, cov))
        return wl.VelocityReport(
            time=dt_ms, vx=float(v[0]), vy=float(v[1]), vz=float(v[2]), fom=fom, covariance=c,
            altitude=self.altitude, transducers=tuple(beams), velocity_valid=valid, status=0,
            tracking_mode="water" if self.water_tracking else "bottom", time_of_validity=unix_us,
            time_of_transmission=unix_us + 20_000)

    def _integrate(self, v_body: Array, yaw: float, dt: float, fom: float) -> None:
        """Dead reckoning: the measured velocity, in the frame of the DVL at the last reset."""
        if self.dr_yaw0 is None:
            self.dr_yaw0 = yaw
        if not 0.0 < dt <= 2.0 or self.water_tracking:
            return
        self.dr_position = self.dr_position + _yaw_rotation(yaw - self.dr_yaw0) @ v_body * dt
        self.dr_std += fom * dt

    def dead_reckoning_due(self, t: float) -> bool:
        return t >= self.next_dr

    def dead_reckoning(self, t: float, yaw: float, uptime: float) -> wl.DeadReckoningReport:
        """The ``position_local`` report at ``t`` [s] (``uptime`` [s]: the device's time stamp)."""
        self.next_dr = t + 1.0 / DEAD_RECKONING_HZ
        yaw0 = yaw if self.dr_yaw0 is None else self.dr_yaw0
        p = self.dr_position
        return wl.DeadReckoningReport(ts=uptime, x=float(p[0]), y=float(p[1]), z=float(p[2]), std=self.dr_std,
                                      roll=0.0, pitch=0.0, yaw=math.degrees(yaw - yaw0) % 360.0,
                                      status=0 if self.locked else 1)

    # ----------------------------------------------------------------- commands
    def config(self) -> dict[str, Any]:
        return {"speed_of_sound": self.speed_of_sound, "acoustic_enabled": self.acoustic_enabled,
                "dark_mode_enabled": self.dark_mode_enabled,
                "mounting_rotation_offset": self.mounting_rotation_offset, "range_mode": self.range_mode,
                "periodic_cycling_enabled": self.periodic_cycling_enabled}

    def handle(self, cmd: wl.Command) -> wl.Response:
        """The device's answer to ``cmd`` (its state changed as the A50's would)."""
        c = cmd.command
        if c == "get_config":
            return wl.Response(response_to=c, success=True, result=self.config())
        if c == "set_config":
            p = cmd.parameters or {}
            for k, v in p.items():
                if k == "range_mode":
                    self.range_mode = str(v)
                    self.water_tracking = v == "wt"
                    self.next_ping = 0.0
                else:
                    setattr(self, k, float(v) if k in ("speed_of_sound", "mounting_rotation_offset") else v)
            return wl.Response(response_to=c, success=True)
        if c == "reset_dead_reckoning":
            self.dr_position, self.dr_std, self.dr_yaw0 = np.zeros(3), 0.0, None
            return wl.Response(response_to=c, success=True)
        if c == "trigger_ping":
            if self.acoustic_enabled or self.triggers >= 15:
                return wl.Response(response_to=c, success=False,
                                   error_message="queue full" if self.triggers >= 15 else
                                   "trigger_ping needs acoustic_enabled false")
            self.triggers += 1
            return wl.Response(response_to=c, success=True)
        if c == "get_version_info":
            return wl.Response(response_to=c, success=True,
                               result={"product_name": "DVL A50", "version_short": VERSION.split()[0],
                                       "version": VERSION, "variant": "standard", "is_ready": True})
        return wl.Response(response_to=c, success=True)  # calibrate_gyro: nothing to calibrate here
