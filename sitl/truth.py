"""Ground truth of an ArduSub SITL vehicle on the bus: the ``sim`` service when the vehicle is
ArduPilot's own firmware (``deploy.launch --sitl ardusub``) instead of ``python -m sim``.

    python -m sitl.truth --scenario DERIVED.toml --sitl tcp:127.0.0.1:5772 [--home LAT,LON]
                             [--truth-hz HZ] [zenoh options]

It reads SIM_STATE from a spare SITL serial port and publishes :class:`protocol.messages.Truth`; what it
reads, when it applies the scenario's current and its MAVLink identity: docs/ardusub.md, "The truth
bridge". The vehicle's messages are read by :class:`protocol.vehicle_session.VehicleSession`.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from protocol import keys
from protocol import vehicle_session as vs
from protocol.bus import (
    Bus,
    BusConfig,
    LogOptions,
    open_session,
    parse_service,
    run_cli,
)
from protocol.cli_args import rate
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link
from protocol.messages import Status, Truth
from protocol.scenario import Scenario, ScenarioError, load_scenario
from protocol.vehicle_session import VehicleSession
from sim.physics import ObstacleMap
from sitl import ArdusubError
from sitl.frame import local_ned, map_origin
from sitl.wind import WIND_PARAMS, current_from_wind, wind_params

log = logging.getLogger("sitl.truth")
SERVICE = "sim"
SYSTEM_ID = 254
COMPONENT_ID = 190
MSG_SIM_STATE = 108
MSG_GPS_GLOBAL_ORIGIN = 49


# --------------------------------------------------------------------- pure core
@dataclass
class TruthCore:
    """What the bridge knows of the SITL's truth (no IO; positions in the local frame)."""

    grid: ObstacleMap
    origin: tuple[float, ...]  # local position of cell (0, 0(, 0)) [m]
    ndim: int
    home: tuple[int, int, float]  # (lat, lon [1e-7 deg], alt [m]) until the EKF origin is known
    ref: tuple[int, int, float] | None = None  # EKF origin
    params: dict[str, float] = field(default_factory=dict)
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    armed: bool = False
    mode: str = "UNKNOWN"
    in_contact: bool = False
    contact_since_truth: bool = False
    collisions: int = 0
    samples: int = 0
    boot_ms: int = 0

    def current(self) -> tuple[float, float, float]:
        p = self.params
        return current_from_wind(p.get("SIM_WIND_SPD", 0.0), p.get("SIM_WIND_DIR", 0.0),
                                 p.get("SIM_WIND_DIR_Z", 0.0)) if p.get("SIM_WIND_T", 1.0) == 1.0 \
            else (math.nan, math.nan, math.nan)

    def wind_matches(self, wind: dict[str, float]) -> bool:
        """True when the SITL's parameters read back equal ``wind`` (each within 1e-3)."""
        return all(abs(self.params.get(k, math.nan) - v) < 1e-3 for k, v in wind.items())

    def on_sim_state(self, lat_e7: int, lon_e7: int, alt: float, vn: float, ve: float, vd: float) -> bool:
        """One SIM_STATE; True when a collision starts with it."""
        vals = (alt, vn, ve, vd)
        if not all(math.isfinite(v) for v in vals):
            return False
        n, e, d = local_ned(lat_e7, lon_e7, alt, self.ref or self.home)
        self.position = (n, e, d)
        self.velocity = (float(vn), float(ve), float(vd))
        self.samples += 1
        p_map = np.asarray(self.position[: self.ndim]) - np.asarray(self.origin)
        contact = not self.grid.free_at(p_map)
        started = contact and not self.in_contact
        if started:
            self.collisions += 1
        self.in_contact = contact
        self.contact_since_truth = self.contact_since_truth or contact
        return started

    def truth(self, stamp: float) -> Truth:
        n = self.ndim
        cur = tuple(0.0 if not math.isfinite(c) else c for c in self.current())
        vel = self.velocity
        t = Truth(stamp=stamp, position=self.position[:n], velocity=vel[:n], current=cur[:n],
                  water_velocity=tuple(v - c for v, c in zip(vel[:n], cur[:n], strict=True)),
                  collided=self.contact_since_truth or self.in_contact, collisions=self.collisions,
                  armed=self.armed, mode=self.mode, sim_time=max(0.0, self.boot_ms / 1000.0))
        self.contact_since_truth = False
        return t


def core_for(sc: Scenario, home: tuple[float, float]) -> TruthCore:
    return TruthCore(grid=ObstacleMap(sc.occupancy(), sc.cell_size), origin=map_origin(sc.raw, sc.ndim),
                     ndim=sc.ndim, home=(round(home[0] * 1e7), round(home[1] * 1e7), 0.0))


# --------------------------------------------------------------------- adapter
@dataclass(frozen=True, slots=True, kw_only=True)
class BridgeConfig:
    bus: BusConfig
    vehicle: str
    scenario: Path
    sitl: str  # pymavlink connection string of a spare SITL serial port
    home: tuple[float, float] = (47.0, 8.0)
    truth_hz: float = 20.0
    apply_current: bool = True


class Bridge:
    def __init__(self, bus: Bus, cfg: BridgeConfig, core: TruthCore, wind: dict[str, float]) -> None:
        self.bus, self.cfg, self.core = bus, cfg, core
        self.wind = wind  # the scenario's current, applied once GUIDED and armed
        self.lock = threading.Lock()
        self.conn: Any = None
        # what the vehicle's HEARTBEAT, PARAM_VALUE and GPS_GLOBAL_ORIGIN mean (its due() is not used:
        # the bridge sends no HEARTBEAT)
        self.session = VehicleSession(source_system=SYSTEM_ID, source_component=COMPONENT_ID)
        self.current_applied = False
        self.published = 0
        self.publish_errors = 0
        self.connects = 0
        self.last_sim_state = -math.inf  # monotonic
        self.next_truth = 0.0

    @property
    def target(self) -> tuple[int, int] | None:
        """The vehicle's (system, component), once its HEARTBEAT came."""
        s = self.session
        return None if s.target_system is None else (s.target_system, s.target_component)

    def status(self) -> Status:
        with self.lock:
            c = self.core
            d: dict[str, Any] = {
                "vehicle": "ardusub-sitl", "scenario": self.cfg.scenario.name, "sitl": self.cfg.sitl,
                "connected": self.target is not None, "connects": self.connects,
                "sim_state_samples": c.samples, "mode": c.mode, "armed": c.armed,
                "position": list(c.position), "current": list(c.current()), "current_applied":
                self.current_applied, "ekf_origin": list(c.ref) if c.ref else None,
                "collisions": c.collisions, "truth_published": self.published,
                "publish_errors": self.publish_errors, "wind_params": dict(c.params)}
        return Status(stamp=time.time(), service=SERVICE, state="running" if d["connected"] else "waiting",
                      uptime_s=self.bus.uptime(), details=d)

    # MAVLink out -------------------------------------------------------------
    def _request_streams(self) -> None:
        assert self.target is not None
        system, component = self.target
        send = self.conn.mav.send
        send(ml_comp.message_interval_command(system, component, MSG_SIM_STATE, 1.0 / self.cfg.truth_hz))
        if self.core.ref is None:
            send(ml_comp.request_message_command(system, component, MSG_GPS_GLOBAL_ORIGIN))
        for name in WIND_PARAMS:
            send(ml_comp.param_request_read(system, component, name))

    def _apply_current(self) -> None:
        assert self.target is not None
        for name, value in self.wind.items():
            self.conn.mav.send(ml_comp.param_set(*self.target, name, value))

    # MAVLink in --------------------------------------------------------------
    def handle(self, msg: Any) -> None:
        if msg.get_type() == "BAD_DATA":
            return
        with self.lock:
            events = self.session.handle(msg, time.monotonic())
            if self.target is None or msg.get_srcSystem() != self.target[0]:
                return
            tb = getattr(msg, "time_boot_ms", None)
            if isinstance(tb, int) and tb > 0:
                self.core.boot_ms = tb
            for ev in events:
                if isinstance(ev, vs.Heartbeat):
                    self.core.armed, self.core.mode = ev.armed, ev.mode
                elif isinstance(ev, vs.ParamValue) and ev.name in WIND_PARAMS:
                    self.core.params[ev.name] = ev.value
                elif isinstance(ev, vs.EkfOrigin):
                    self.core.ref = (round(ev.latitude * 1e7), round(ev.longitude * 1e7), ev.altitude)
                    log.info("EKF origin %s", self.core.ref)
            found = any(isinstance(ev, vs.VehicleFound) for ev in events)
            sim = next((ev for ev in events if isinstance(ev, vs.SimState)), None)
            if found or sim is None:
                truth = None
            else:
                self.last_sim_state = time.monotonic()
                started = self.core.on_sim_state(sim.latitude_e7, sim.longitude_e7, sim.altitude,
                                                 *sim.velocity)
                truth = self.core.truth(time.time())
                collisions = self.core.collisions
        if found:
            log.info("SITL vehicle is system %d component %d", *self.target)
            self._request_streams()
        if truth is not None:
            try:
                if started:
                    pos = [round(x, 3) for x in truth.position]
                    self.bus.event("collision", f"collision at {pos} m (collision {collisions})",
                                   level="warning", position=pos, collisions=collisions)
                self.bus.publish(keys.truth(self.bus.vehicle), truth)
                self.published += 1
            except Exception:  # the bus must not stop the bridge: count, log, go on
                self.publish_errors += 1
                log.exception("publishing truth failed")

    def run(self, stop: threading.Event) -> None:
        next_poll = 0.0
        while not stop.is_set():
            self.bus.serve()  # status queries are answered on this thread
            if self.conn is None:
                try:
                    self.conn = ml_link.connect(self.cfg.sitl, source_system=SYSTEM_ID,
                                           source_component=COMPONENT_ID)
                    self.connects += 1
                    log.info("connected to the SITL on %s", self.cfg.sitl)
                except OSError as exc:  # the SITL is not listening yet
                    log.debug("SITL not reachable on %s: %s", self.cfg.sitl, exc)
                    stop.wait(0.5)
                    continue
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.1)
            except (OSError, ml_link.MAVError) as exc:
                log.warning("SITL link: %s", exc)
                stop.wait(0.2)
                continue
            if msg is not None:
                try:
                    self.handle(msg)
                except Exception:  # one odd packet must not end the bridge
                    log.exception("failed to handle %s", msg.get_type())
            now = time.monotonic()
            if self.target is not None and now >= next_poll:
                next_poll = now + 1.0
                with self.lock:
                    engaged = self.core.armed and self.core.mode == "GUIDED"
                    if engaged and self.wind and not self.current_applied:
                        if self.core.wind_matches(self.wind):
                            self.current_applied = True
                            self.bus.event("current_set", "water current set: SIM_WIND " + ", ".join(
                                f"{k}={v:g}" for k, v in self.wind.items()), params=dict(self.wind))
                        else:
                            self._apply_current()
                    # SIM_STATE rate, EKF origin and SIM_WIND_* again every second: cheap, and it
                    # follows a PARAM_SET made by anyone else (and a SITL that forgot the rate)
                    self._request_streams()

    def close(self) -> None:
        if self.conn is not None:
            try:
                self.conn.close()
            except (OSError, AttributeError):  # pymavlink's tcp close after a lost socket
                pass


def main(cfg: BridgeConfig, stop: threading.Event) -> int:
    try:
        sc = load_scenario(cfg.scenario)
        core = core_for(sc, cfg.home)
        wind = (wind_params(sc.current.model, sc.current.speed, sc.current.direction_deg,
                            sc.current.elevation_deg, sc.ndim) if cfg.apply_current else {})
    except (ScenarioError, ArdusubError, ValueError) as exc:
        log.error("%s", exc)
        return 2
    with open_session(cfg.bus) as session:
        bus = Bus(session, cfg.vehicle, SERVICE)
        br = Bridge(bus, cfg, core, wind)
        bus.set_status(br.status)
        try:
            bus.event("started", f"ArduSub SITL truth bridge for {sc.name} on {cfg.sitl}")
            br.run(stop)
            bus.event("stopped", f"truth bridge stopped after {br.published} Truth samples")
        finally:
            br.close()
            bus.close()
    return 0


def parse_args(argv: list[str]) -> tuple[BridgeConfig, LogOptions]:
    p = argparse.ArgumentParser(prog="python -m sitl.truth", description=__doc__.split("\n")[0])
    p.add_argument("--scenario", type=Path, required=True, help="the scenario as the stack sees it")
    p.add_argument("--sitl", required=True, help="connection string of a spare SITL port, e.g. "
                                                 "tcp:127.0.0.1:5762")
    p.add_argument("--home", default="47.0,8.0", help="LAT,LON of the SITL's --home [deg]")
    p.add_argument("--truth-hz", type=rate(1.0, 100.0), default=20.0, help="Truth publication rate [Hz]")
    p.add_argument("--no-current", action="store_true", help="do not PARAM_SET the scenario's current")
    a = parse_service(p, SERVICE, argv)  # the vehicle file's [vehicle], [zenoh], [logging]
    try:
        lat, lon = (float(x) for x in a.ns.home.split(","))
    except ValueError as exc:
        p.error(f"--home LAT,LON: {exc}")
    return BridgeConfig(bus=a.bus, vehicle=a.vehicle, scenario=a.ns.scenario, sitl=a.ns.sitl,
                        home=(lat, lon), truth_hz=a.ns.truth_hz, apply_current=not a.ns.no_current), a.log

if __name__ == "__main__":
    sys.exit(run_cli(SERVICE, parse_args, main))
