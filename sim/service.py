"""The simulator service: the SITL vehicle (sim.loop) plus its Zenoh side.

    python -m sim --scenario FILE [--mavlink URL] [--gcs URL ...] [--signing-key FILE] [--rate HZ]
                  [--truth-hz HZ] [zenoh options]

``--mavlink`` is the companion computer's link; each ``--gcs`` is one more MAVLink endpoint
(e.g. ``udpin:127.0.0.1:PORT`` or ``tcpin:127.0.0.1:PORT`` for a ground station), as ArduSub's
spare serial ports: the same vehicle answers on every link (docs/conformance.md, "Links").

Data flow: the scenario gives the map (``Scenario.occupancy()``), the vehicle and the current;
:class:`sim.loop.SimLoop` runs the MAVLink vehicle at a fixed rate (sim time == wall time)
and after each tick this adapter publishes ground truth (``protocol.messages.Truth``) on
``uuv/{v}/sim/truth`` at ``--truth-hz`` and a reliable ``collision`` event when a collision
starts. Status (mode, armed, counters of refused / bad MAVLink input) on
``uuv/{v}/status/sim``; presence on ``uuv/{v}/alive/sim``.

Optional scenario keys in ``[sim]``: ``depth`` [m] (constant depth of a 2D vehicle, default 2),
``origin`` = [lat, lon] [deg] for GLOBAL_POSITION_INT (default [47.0, 8.0]), ``water_density``
[kg/m^3] (1000 fresh water, the default; 1024 sea water), ``ekf_delay_s`` [s] (how long after
boot the vehicle has no position estimate and refuses GUIDED, default 2; the real ArduSub
takes about 30-40 s), ``seed`` (integer, default 0: the simulated sensors' noise), and a
simulated DVL's water track: ``dvl_rate_hz`` [Hz] (0, the default: no DVL; else in (0, 50]),
``dvl_noise`` [m/s] (1-sigma per body axis, default 0.01) and ``dvl_lock_loss`` = [[start, end],
...] [s of sim time] (windows without water lock).
The simulated Water Linked DVL A50 on TCP (sim.dvl, sim.dvl_server; docs/dvl.md): ``dvl_port``
(or ``--dvl-port``; absent: none), ``seafloor_depth`` [m] (NED z of the seafloor; default a 3D map's
lowest free layer, 10 m for a 2D map), ``dvl_ping_hz`` (0, the default: the A50's rate for the
altitude; else in [2, 15]) and ``dvl_water_tracking`` (start in water-track mode, default false);
``dvl_lock_loss`` windows apply to it too, and ``dvl_link_cut`` = [[start, end], ...] sim-time windows
in which its TCP side closes every connection and refuses new ones (a cut cable, for the tests).

``[vehicle] velocity_semantics`` (protocol.scenario) chooses the vehicle: ``water_relative``
(sim.physics, the paper's first-order vehicle) or ``over_ground`` (ArduSub GUIDED: sim.autopilot
on sim.hydro's vectored SITL body); see sim.world.World.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from protocol import dvl as wl
from protocol import keys
from protocol.bus import Bus, BusConfig, open_session
from protocol.mavlink import ardusub as ml_sub
from protocol.mavlink import link as ml_link
from protocol.messages import Status, Truth
from protocol.scenario import Scenario, ScenarioError, load_scenario, sim_depth
from sim.current_files import scenario_current
from sim.dvl import DvlConfig, Seabed, SimDvl
from sim.dvl_server import DvlServer
from sim.emulator import ArduSub
from sim.hydro import NOMINAL
from sim.hydro_file import load_hydro
from sim.loop import Link, MavlinkVehicle, SimLoop, Tick
from sim.physics import BodyState, ObstacleMap
from sim.world import DvlSpec, World

log = logging.getLogger("sim")
SERVICE = "sim"
DEFAULT_MAVLINK = "udpout:127.0.0.1:14550"
DEFAULT_EKF_DELAY = 2.0  # [s] [sim] ekf_delay_s: GUIDED is refused this long after boot


@dataclass(frozen=True, slots=True, kw_only=True)
class SimConfig:
    bus: BusConfig
    vehicle: str
    scenario: Path
    mavlink: str = DEFAULT_MAVLINK
    gcs: tuple[str, ...] = ()  # more MAVLink endpoints (a ground station's)
    signing_key: Path | None = None
    rate: float = 50.0  # [Hz] physics and MAVLink loop
    truth_hz: float = 20.0  # [Hz] Truth publication
    system_id: int = ml_link.VEHICLE_SYSTEM
    ekf_delay: float | None = None  # [s] overrides the scenario's [sim] ekf_delay_s
    dvl_port: int | None = None  # overrides the scenario's [sim] dvl_port (0: any free port)
    radius: float | None = None  # [m] the hull's radius; overrides the scenario's [vehicle] radius


def _sim_table(sc: Scenario) -> dict[str, Any]:
    t = sc.raw.get("sim", {}) or {}
    if not isinstance(t, dict):
        raise ScenarioError("[sim] must be a table")
    return t


def build_world(sc: Scenario, radius: float | None = None) -> tuple[World, dict[str, Any]]:
    """The physical world of scenario ``sc`` and its ``[sim]`` options (validated); ``radius`` [m]
    overrides the scenario's hull radius."""
    t = _sim_table(sc)
    depth = sim_depth(sc)
    origin = t.get("origin", [47.0, 8.0])
    density = t.get("water_density", ml_sub.FRESH_WATER)
    ekf_delay = t.get("ekf_delay_s", DEFAULT_EKF_DELAY)
    if (not isinstance(origin, list) or len(origin) != 2
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in origin)
            or not (-89.0 <= origin[0] <= 89.0 and -180.0 <= origin[1] <= 180.0)):
        raise ScenarioError("[sim] origin must be [latitude, longitude] in degrees")
    if isinstance(density, bool) or not isinstance(density, (int, float)) or not 900 <= density <= 1100:
        raise ScenarioError(f"[sim] water_density must lie in [900, 1100] kg/m^3, got {density!r}")
    if (isinstance(ekf_delay, bool) or not isinstance(ekf_delay, (int, float))
            or not 0.0 <= ekf_delay <= 600.0):
        raise ScenarioError(f"[sim] ekf_delay_s must be a number of seconds in [0, 600], got {ekf_delay!r}")
    dvl = dvl_spec(t)
    seed = t.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise ScenarioError(f"[sim] seed must be an integer in [0, 2^32), got {seed!r}")
    occ = sc.occupancy()
    grid = ObstacleMap(occ, sc.cell_size, sc.origin, radius=sc.radius if radius is None else radius)
    if not grid.free_at(sc.start):
        hull = f" (or its hull of radius {grid.radius:g} m overlaps one)" if grid.radius > 0 else ""
        raise ScenarioError(f"[vehicle] start {list(sc.start)} is in an obstacle{hull} or outside the map")
    try:
        current = scenario_current(sc, float(depth))
        body = load_hydro(sc.hydro) if sc.hydro is not None else NOMINAL
    except ValueError as exc:
        raise ScenarioError(str(exc)) from exc
    world = World(grid=grid, current=current, state=BodyState.at(sc.start), tau=sc.time_constant,
                  max_speed=sc.max_speed, depth=float(depth), ground_velocity=np.zeros(sc.ndim),
                  semantics=sc.velocity_semantics, dvl=dvl, seed=seed, hydro_params=body)
    return world, {"origin": (float(origin[0]), float(origin[1])), "density": float(density),
                   "ekf_delay": float(ekf_delay)}


def describe_body(world: World) -> str:
    """The simulated vehicle's hydrodynamics in one line (logged at start-up)."""
    if world.vehicle is None:
        return f"first-order water-relative vehicle, tau {world.tau:g} s, max speed {world.max_speed:g} m/s"
    h = world.vehicle.hydro
    k = ", ".join(f"{x:.2f}" for x in h.drag_k)
    return (f"{h.name}: drag k [{k}] N/(m/s)^2, linear {list(h.drag_linear)}, "
            f"added mass {list(h.added_mass)} kg, thrust {h.thrust:g} N, lag {h.thrust_lag:g} s, "
            f"efficiency {list(h.efficiency)}, "
            f"tether {h.tether_pull:g} N towards {h.tether_direction_deg:g} deg, drag {h.tether_drag:g}")


def dvl_spec(t: dict[str, Any]) -> DvlSpec:
    """The ``[sim] dvl_*`` keys, validated."""
    def num(key: str, default: float, lo: float, hi: float, lo_open: bool = False) -> float:
        x = t.get(key, default)
        if (isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x)
                or not (lo < x if lo_open else lo <= x) or not x <= hi):
            raise ScenarioError(f"[sim] {key} must be a number in {'(' if lo_open else '['}{lo:g}, {hi:g}], "
                                f"got {x!r}")
        return float(x)
    rate = num("dvl_rate_hz", 0.0, 0.0, 50.0)
    noise = num("dvl_noise", 0.01, 0.0, 1.0)
    return DvlSpec(rate_hz=rate, noise=noise, lock_loss=sim_windows(t, "dvl_lock_loss"))


def sim_windows(t: dict[str, Any], key: str) -> tuple[tuple[float, float], ...]:
    """The ``[sim] key`` list of [start, end] sim-time windows [s], validated (none when absent)."""
    windows = t.get(key, [])
    if not isinstance(windows, list):
        raise ScenarioError(f"[sim] {key} must be a list of [start, end] windows [s]")
    out = []
    for i, w in enumerate(windows):
        numbers = isinstance(w, list) and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in w)
        if not numbers or len(w) != 2 or not 0.0 <= w[0] < w[1]:
            raise ScenarioError(f"[sim] {key}[{i}] must be [start, end] with 0 <= start < end [s], "
                                f"got {w!r}")
        out.append((float(w[0]), float(w[1])))
    return tuple(out)


def build_dvl(sc: Scenario, world: World, port: int | None) -> SimDvl | None:
    """The simulated DVL of ``[sim]`` (None without a port), validated."""
    return dvl_device(sc, world.grid, world.dvl, world.seed, port)


def dvl_device(sc: Scenario, grid: ObstacleMap, spec: DvlSpec, seed: int, port: int | None) -> SimDvl | None:
    """:func:`build_dvl` for any simulator's vehicle: ``grid`` its map, ``spec`` the ``[sim] dvl_*``
    keys (:func:`dvl_spec`), ``seed`` the ``[sim] seed``."""
    t = _sim_table(sc)
    port = t.get("dvl_port") if port is None else port
    if port is None:
        return None
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise ScenarioError(f"[sim] dvl_port must be a TCP port in [0, 65535], got {port!r}")
    floor = t.get("seafloor_depth")
    if floor is not None and (isinstance(floor, bool) or not isinstance(floor, (int, float))
                              or not math.isfinite(floor) or not 0.0 < floor <= 11000.0):
        raise ScenarioError(f"[sim] seafloor_depth must be a number of metres in (0, 11000], got {floor!r}")
    hz = t.get("dvl_ping_hz", 0.0)
    if isinstance(hz, bool) or not isinstance(hz, (int, float)) or not (hz == 0 or 2.0 <= hz <= 15.0):
        raise ScenarioError("[sim] dvl_ping_hz must be 0 (the A50's rate for the altitude) or in [2, 15] "
                            f"Hz, got {hz!r}")
    wt = t.get("dvl_water_tracking", False)
    if not isinstance(wt, bool):
        raise ScenarioError(f"[sim] dvl_water_tracking must be true or false, got {wt!r}")
    cfg = DvlConfig(water_noise=spec.noise, ping_hz=float(hz), lock_loss=spec.lock_loss,
                    link_cut=sim_windows(t, "dvl_link_cut"))
    dev = SimDvl(Seabed.of(grid, None if floor is None else float(floor)), cfg, seed=seed + 17)
    if wt:
        dev.handle(wl.water_tracking(True))
    return dev


class SimService:
    """The adapter: one Bus, one SimLoop."""

    def __init__(self, bus: Bus, cfg: SimConfig, loop: SimLoop, scenario: Scenario) -> None:
        self.bus = bus
        self.cfg = cfg
        self.loop = loop
        self.vehicle = loop.vehicle
        self.scenario = scenario
        self.truth_period = 1.0 / cfg.truth_hz
        self.next_truth = 0.0
        self.contact_since_truth = False
        self.published = 0
        self.publish_errors = 0
        self.dvl: DvlServer | None = None

    def status(self) -> Status:
        with self.loop.lock:
            v, emu = self.vehicle, self.vehicle.emulator
            pos = [float(x) for x in v.world.state.position]
            details: dict[str, Any] = {
                "scenario": self.scenario.name, "mode": emu.mode, "armed": emu.armed, "position": pos,
                "sim_time": v.world.state.t, "collisions": v.world.collisions,
                "mavlink": self.cfg.mavlink, "gcs": list(self.cfg.gcs), "signing": v.signed,
                "mavlink_counts": v.stats(), "links": v.link_stats(),
                "ekf_ready": emu.ekf_ready, "failsafe_gcs": emu.failsafe_gcs,
                "ticks": self.loop.ticks, "overruns": self.loop.overruns, "stalls": self.loop.stalls,
                "replays": self.loop.replays, "overloaded": self.loop.overloaded,
                "slipped_s": round(self.loop.slipped, 3),
                "truth_published": self.published, "publish_errors": self.publish_errors,
                "dvl": None if self.dvl is None else self.dvl.stats(),
            }
        return Status(stamp=time.time(), service=SERVICE, state="running", uptime_s=self.bus.uptime(),
                      details=details)

    def truth(self) -> Truth:
        w = self.vehicle.world
        return Truth(stamp=time.time(), position=tuple(float(x) for x in w.state.position),
                     velocity=tuple(float(x) for x in w.ground_velocity),
                     current=tuple(float(x) for x in w.current_now()),
                     water_velocity=tuple(float(x) for x in w.state.water_velocity),
                     collided=self.contact_since_truth or w.in_contact, armed=self.vehicle.emulator.armed,
                     mode=self.vehicle.emulator.mode, sim_time=w.state.t, collisions=w.collisions)

    def on_tick(self, tick: Tick) -> None:
        """After each loop tick: the collision event and, when due, Truth. Never raises."""
        w = self.vehicle.world
        self.contact_since_truth = self.contact_since_truth or w.in_contact
        if self.dvl is not None:
            try:
                self.dvl.poll(w, time.time())
            except Exception:  # a DVL client must not stop the vehicle
                log.exception("simulated DVL failed")
        try:
            self.bus.serve()  # status queries are answered on this thread (protocol.bus)
            if tick.collision_started:
                pos = [round(float(x), 3) for x in w.state.position]
                self.bus.event("collision", f"collision at {pos} m (collision {w.collisions})",
                               level="warning", position=pos, collisions=w.collisions)
            if tick.sim_time >= self.next_truth:
                self.bus.publish(keys.truth(self.bus.vehicle), self.truth())
                self.published += 1
                self.contact_since_truth = False
                self.next_truth += self.truth_period
                if self.next_truth < tick.sim_time:
                    self.next_truth = tick.sim_time + self.truth_period
        except Exception:  # the bus must not stop the vehicle: count, log, go on
            self.publish_errors += 1
            log.exception("publishing truth/event failed")


def main(cfg: SimConfig, stop: threading.Event) -> int:
    """Run the simulator until ``stop`` is set; 0 on a clean shutdown, 2 on a bad scenario/key."""
    try:
        scenario = load_scenario(cfg.scenario)
        world, opts = build_world(scenario, cfg.radius)
        log.info("current: %s", world.current.describe())
        log.info("vehicle body: %s", describe_body(world))
        dvl = build_dvl(scenario, world, cfg.dvl_port)
        key = ml_link.load_signing_key(cfg.signing_key) if cfg.signing_key is not None else None
    except (ScenarioError, ml_link.MavlinkError, ValueError, OSError) as exc:
        log.error("%s", exc)
        return 2
    links: list[Link] = []
    for url in (cfg.mavlink, *cfg.gcs):  # the same identity and signing rules on every link
        try:
            conn = ml_link.connect(url, source_system=cfg.system_id,
                                   source_component=ml_link.VEHICLE_COMPONENT,
                              signing_key=key, allow_unsigned=(ml_link.mav2.MAVLINK_MSG_ID_RADIO_STATUS,))
        except (OSError, ValueError) as exc:  # a port in use, a malformed connection string
            log.error("cannot open MAVLink link %s: %s", url, exc)
            for link in links:
                link.conn.close()
            return 2
        links.append(Link(conn, name=url))
    try:
        emulator = ArduSub(world, links=len(links), system_id=cfg.system_id, origin=opts["origin"],
                           ekf_delay=opts["ekf_delay"] if cfg.ekf_delay is None else cfg.ekf_delay)
        emulator.params["BARO_SPEC_GRAV"] = opts["density"] / 1000.0
        vehicle = MavlinkVehicle(links, emulator, signed=key is not None)
        loop = SimLoop(vehicle, rate_hz=cfg.rate)
        try:
            server = None if dvl is None else DvlServer(dvl, port=int(cfg.dvl_port if cfg.dvl_port is not None
                                                                  else _sim_table(scenario)["dvl_port"]))
        except OSError as exc:
            log.error("cannot open the simulated DVL's TCP port: %s", exc)
            return 2
        with open_session(cfg.bus) as session:
            bus = Bus(session, cfg.vehicle, SERVICE)
            svc = SimService(bus, cfg, loop, scenario)
            svc.dvl = server
            bus.set_status(svc.status)
            try:
                if server is not None:
                    bus.event("started", f"simulated DVL A50 on tcp 127.0.0.1:{server.port} "
                              f"(seafloor at {server.device.seabed.floor:g} m)", dvl_port=server.port)
                bus.event("started", f"simulating {scenario.name} ({scenario.ndim}D, "
                          f"{scenario.velocity_semantics} vehicle, current "
                          f"{scenario.current.model} {scenario.current.speed:g} m/s) on {cfg.mavlink}"
                          + "".join(f", {url}" for url in cfg.gcs)
                          + (" with MAVLink signing" if key else ""))
                loop.run(stop, on_tick=svc.on_tick)
                behind = (f"; the machine was too busy for the loop: {loop.slipped:.1f} s of wall time not "
                          f"simulated over {loop.overloaded} ticks" if loop.slipped > 0.0 else "")
                bus.event("stopped", f"simulator stopped after {loop.sim_time:.1f} s, "
                          f"{world.collisions} collision(s){behind}")
            finally:
                bus.close()
                if server is not None:
                    server.close()
    finally:
        for link in links:
            link.conn.close()
    return 0
