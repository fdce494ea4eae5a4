"""Ground truth of an ArduSub SITL vehicle on the bus: the ``sim`` service when the vehicle is
ArduPilot's own firmware (``deploy.launch --sitl ardusub``) instead of ``python -m sim``.

    python -m sitl.truth --scenario DERIVED.toml --sitl tcp:127.0.0.1:5772 [--home LAT,LON]
                             [--truth-hz HZ] [zenoh options]

It connects to one of the SITL's spare serial ports (SERIAL1, TCP 5762 + 10·instance), asks for
``SIM_STATE`` (the simulator's true state, ``libraries/SITL/SITL.cpp``) at 20 Hz with
``MAV_CMD_SET_MESSAGE_INTERVAL`` and publishes :class:`protocol.messages.Truth` on
``uuv/{v}/sim/truth`` at each one:

- ``position``: SIM_STATE lat/lon (``lat_int``/``lon_int``, 1e-7 deg; the float fields are
  float32 degE7, ~0.35 m steps) and altitude in the local NED frame of the EKF origin
  (``GPS_GLOBAL_ORIGIN``, asked for with ``MAV_CMD_REQUEST_MESSAGE``; ``--home`` until then);
  velocity from ``vn, ve, vd``;
- ``current``: from the SITL's own ``SIM_WIND_SPD/DIR/DIR_Z`` (read back with PARAM_REQUEST_READ
  and every PARAM_VALUE, so a PARAM_SET by anyone is followed); ``water_velocity = velocity -
  current``;
- ``armed``/``mode`` from the vehicle's HEARTBEAT; ``collided``/``collisions`` against the
  scenario's map in the local frame (``[map] origin`` = local position of cell (0, 0)); a
  ``collision`` event when a contact starts.

The scenario's ``[current]`` is applied by PARAM_SET the first time the vehicle reports GUIDED
and armed (the SITL boots with SIM_WIND_SPD 0: a disarmed vehicle would drift with the current
while its EKF is not ready for GUIDED). Its MAVLink identity is system 254 (never
``MAV_GCS_SYSID``, so it keeps no GCS failsafe at bay); it sends no HEARTBEAT.
Status on ``uuv/{v}/status/sim``; presence on ``uuv/{v}/alive/sim``.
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
from protocol import mavlink as ml
from protocol.bus import (
    Bus,
    BusConfig,
    LogOptions,
    add_service_arguments,
    bus_config_from_args,
    log_options,
    open_session,
    parse_service_args,
    run_cli,
)
from protocol.messages import Status, Truth
from protocol.scenario import Scenario, ScenarioError, load_scenario
from sim.physics import ObstacleMap
from sitl import ArdusubError
from sitl.frame import local_ned, map_origin
from sitl.wind import WIND_PARAMS, current_from_wind, wind_params

log = logging.getLogger("sitl.truth")
SERVICE = "sim"
SYSTEM_ID = 254
COMPONENT_ID = 190
mav2 = ml.mav2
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
        self.target: tuple[int, int] | None = None
        self.current_applied = False
        self.published = 0
        self.publish_errors = 0
        self.connects = 0
        self.last_sim_state = -math.inf  # monotonic
        self.next_truth = 0.0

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
    def _command(self, cmd: int, *params: float) -> None:
        assert self.target is not None
        p = list(params) + [0.0] * (7 - len(params))
        self.conn.mav.command_long_send(self.target[0], self.target[1], cmd, 0, *p)

    def _request_streams(self) -> None:
        assert self.target is not None
        self._command(mav2.MAV_CMD_SET_MESSAGE_INTERVAL, MSG_SIM_STATE, 1e6 / self.cfg.truth_hz)
        if self.core.ref is None:
            self._command(mav2.MAV_CMD_REQUEST_MESSAGE, MSG_GPS_GLOBAL_ORIGIN)
        for name in WIND_PARAMS:
            self.conn.mav.param_request_read_send(self.target[0], self.target[1], name.encode(), -1)

    def _apply_current(self) -> None:
        assert self.target is not None
        for name, value in self.wind.items():
            self.conn.mav.param_set_send(self.target[0], self.target[1], name.encode(), float(value),
                                         mav2.MAV_PARAM_TYPE_REAL32)

    # MAVLink in --------------------------------------------------------------
    def handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        if self.target is None:
            if kind == "HEARTBEAT" and int(msg.type) == mav2.MAV_TYPE_SUBMARINE:
                self.target = (msg.get_srcSystem(), msg.get_srcComponent())
                log.info("SITL vehicle is system %d component %d", *self.target)
                self._request_streams()
            return
        if msg.get_srcSystem() != self.target[0]:
            return
        tb = getattr(msg, "time_boot_ms", None)
        with self.lock:
            if isinstance(tb, int) and tb > 0:
                self.core.boot_ms = tb
            if kind == "HEARTBEAT" and msg.get_srcComponent() == self.target[1]:
                hb = ml.parse_heartbeat(msg)
                self.core.armed, self.core.mode = hb.armed, hb.mode
            elif kind == "PARAM_VALUE":
                name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode()
                name = name.rstrip("\x00")
                if name in WIND_PARAMS:
                    self.core.params[name] = float(msg.param_value)
            elif kind == "GPS_GLOBAL_ORIGIN":
                ref = (int(msg.latitude), int(msg.longitude), msg.altitude / 1000.0)
                if ref != self.core.ref:
                    log.info("EKF origin %s", ref)
                self.core.ref = ref
            elif kind == "SIM_STATE":
                self.last_sim_state = time.monotonic()
                started = self.core.on_sim_state(int(msg.lat_int), int(msg.lon_int), float(msg.alt),
                                                 float(msg.vn), float(msg.ve), float(msg.vd))
                truth = self.core.truth(time.time())
                collisions = self.core.collisions
            else:
                return
        if kind == "SIM_STATE":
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
                    self.conn = ml.connect(self.cfg.sitl, source_system=SYSTEM_ID,
                                           source_component=COMPONENT_ID)
                    self.connects += 1
                    log.info("connected to the SITL on %s", self.cfg.sitl)
                except OSError as exc:  # the SITL is not listening yet
                    log.debug("SITL not reachable on %s: %s", self.cfg.sitl, exc)
                    stop.wait(0.5)
                    continue
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.1)
            except (OSError, ml.MAVError) as exc:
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
    p.add_argument("--truth-hz", type=float, default=20.0)
    p.add_argument("--no-current", action="store_true", help="do not PARAM_SET the scenario's current")
    add_service_arguments(p)
    ns = parse_service_args(p, SERVICE, argv)  # the vehicle file's [vehicle], [zenoh], [logging]
    try:
        lat, lon = (float(x) for x in ns.home.split(","))
        vehicle = keys.check_vehicle(ns.vehicle)
    except ValueError as exc:
        p.error(f"--home LAT,LON / --vehicle: {exc}")
    if not (math.isfinite(ns.truth_hz) and 1.0 <= ns.truth_hz <= 100.0):
        p.error("--truth-hz must lie in [1, 100]")
    return BridgeConfig(bus=bus_config_from_args(ns), vehicle=vehicle, scenario=ns.scenario, sitl=ns.sitl,
                        home=(lat, lon), truth_hz=ns.truth_hz, apply_current=not ns.no_current), \
        log_options(ns)


if __name__ == "__main__":
    sys.exit(run_cli(SERVICE, parse_args, main))
