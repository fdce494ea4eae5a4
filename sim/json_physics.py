"""ArduSub SITL on the project's physics: the ``sim`` service when the vehicle is ArduPilot's own
firmware run with ``--model JSON:127.0.0.1`` (``deploy.launch --sitl ardusub --physics json``).

    python -m sim.json_physics --scenario DERIVED.toml (--instance N | --port P)
                               [--truth-hz HZ] [--stats FILE] [zenoh options]

It listens on UDP 127.0.0.1:``9002 + 10 N`` for SITL's servo packets, steps the vehicle of
:class:`sim.json_fdm.FdmCore` (the 6-DOF body of :mod:`sim.rigid_body` in the scenario's current,
against its obstacles) by one frame per packet and answers each to its sender with the compact JSON
state; SITL's clock follows the answers' ``timestamp`` (lock-step). The scenario is the derived one
(:func:`sitl.frame.shift_scenario`: the start at local (0, 0)), the surface at ``z = 0``.

On the bus: :class:`protocol.messages.Truth` on ``uuv/{v}/sim/truth`` at ``--truth-hz`` of sim
time (``armed``/``mode`` as the vehicle reports them on ``uuv/{v}/nav``; the current acts once the
vehicle is first seen armed in GUIDED, as the SIM_WIND path does), a ``collision`` event when a
contact starts, status on ``uuv/{v}/status/sim`` (frames, re-sends, the loop's timing), presence on
``uuv/{v}/alive/sim``. docs/ardusub.md, "The physics backend", has the rest.

With ``[sim] dvl_port`` (or ``--dvl-port``) it also serves the simulated Water Linked DVL A50
(sim.dvl, sim.dvl_server; docs/dvl.md) on that TCP port: the body's true velocity and heading, the
current for water track, the scenario's seafloor, polled between frames on the loop's thread.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import socket
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from protocol import keys
from protocol.bus import (
    Bus,
    BusConfig,
    LogOptions,
    open_session,
    parse_service,
    run_cli,
    subscribe_decoded,
)
from protocol.cli_args import rate
from protocol.messages import NavState, Status, Truth
from protocol.scenario import Scenario, ScenarioError, load_scenario, sim_depth
from sim import rigid_body as rb
from sim.current_files import load_grid
from sim.currents import make_current
from sim.dvl import DvlInput
from sim.dvl_server import DvlServer
from sim.hydro import NOMINAL
from sim.hydro_file import load_hydro
from sim.json_fdm import FdmCore, FrameError, decode_servo
from sim.physics import ObstacleMap
from sim.service import dvl_device, dvl_spec

log = logging.getLogger("sim.json_physics")
SERVICE = "sim"
BASE_PORT = 9002  # SITL's JSON control port of instance 0; + 10 per instance
DVL_POLL_S = 0.01  # [s] of sim time between two polls of the DVL's sockets (its pings are <= 15 Hz)


def json_port(instance: int) -> int:
    """The UDP port where SITL instance ``instance`` sends its servo packets."""
    return BASE_PORT + 10 * instance


@dataclass(frozen=True, slots=True, kw_only=True)
class PhysicsConfig:
    bus: BusConfig
    vehicle: str
    scenario: Path
    port: int  # UDP port on 127.0.0.1
    truth_hz: float = 20.0
    stats: Path | None = None  # the loop's timing as JSON, written when it stops
    current_origin: tuple[float, ...] = ()  # [m] local 0 in the current field's frame
    dvl_port: int | None = None  # overrides the scenario's [sim] dvl_port (0: any free port)


@dataclass
class Timing:
    """How the lock-step held (wall clock): frames per second overall and per whole wall second
    (a second *holds* the rate when it has at least 99 % of the frame rate's frames: SITL and the
    physics together kept up), the worst gap between two packets, and the physics' own part: the
    time from a packet's arrival to its answer and the answers later than one frame period."""

    frames: int = 0
    first_wall: float = math.nan
    last_wall: float = math.nan
    first_sim: float = 0.0
    worst_gap: float = 0.0  # [s]
    frame_rate: int = 0  # [Hz] the last packet's
    window_start: float = math.nan  # [s] wall
    window_frames: int = 0
    seconds: int = 0  # whole wall seconds counted
    seconds_held: int = 0  # of them with >= 99 % of the frame rate's frames
    worst_second: int = -1  # the fewest frames in one of them
    answer_total: float = 0.0  # [s]
    answer_max: float = 0.0  # [s]
    answered_late: int = 0  # answers later than one frame period after their packet

    def on_answer(self, seconds: float, frame_rate: int) -> None:
        self.answer_total += seconds
        self.answer_max = max(self.answer_max, seconds)
        if seconds * frame_rate > 1.0:
            self.answered_late += 1

    def on_frame(self, wall: float, sim_t: float, frame_rate: int) -> None:
        if self.frames == 0:
            self.first_wall, self.first_sim, self.window_start = wall, sim_t, wall
        else:
            self.worst_gap = max(self.worst_gap, wall - self.last_wall)
        while wall - self.window_start >= 1.0:  # close the whole seconds before this frame
            self.seconds += 1
            if self.window_frames >= 0.99 * frame_rate:
                self.seconds_held += 1
            self.worst_second = (self.window_frames if self.worst_second < 0
                                 else min(self.worst_second, self.window_frames))
            self.window_start += 1.0
            self.window_frames = 0
        self.window_frames += 1
        self.last_wall = wall
        self.frames += 1
        self.frame_rate = frame_rate

    def summary(self, sim_t: float) -> dict[str, Any]:
        wall = self.last_wall - self.first_wall if self.frames > 1 else 0.0
        n = self.frames
        return {"frames": n, "wall_s": wall, "sim_s": sim_t - self.first_sim,
                "steps_per_s": (n - 1) / wall if wall > 0 else 0.0,
                "realtime": (sim_t - self.first_sim) / wall if wall > 0 else 0.0,
                "seconds": self.seconds, "seconds_held": self.seconds_held,
                "held": self.seconds_held / self.seconds if self.seconds else 0.0,
                "worst_second_frames": self.worst_second, "worst_gap_s": self.worst_gap,
                "answer_mean_s": self.answer_total / n if n else 0.0,
                "answer_max_s": self.answer_max, "answered_late": self.answered_late,
                "answered_on_time": 1.0 - self.answered_late / n if n else 0.0,
                "frame_rate_hz": self.frame_rate, "cpu_s": sum(os.times()[:2])}


class JsonPhysics:
    """The adapter: a UDP socket to SITL, the core, the bus."""

    def __init__(self, bus: Bus, cfg: PhysicsConfig, core: FdmCore, sock: socket.socket) -> None:
        self.bus, self.cfg, self.core, self.sock = bus, cfg, core, sock
        self.lock = threading.Lock()  # nav from Zenoh's thread
        self.armed = False
        self.mode = "UNKNOWN"
        self.timing = Timing()
        self.bad_packets = 0
        self.published = 0
        self.publish_errors = 0
        self.next_truth = 0.0
        self.contact_since_truth = False
        self.sitl: tuple[str, int] | None = None
        self.dvl: DvlServer | None = None
        self.next_dvl = 0.0
        self.dvl_errors = 0

    def on_nav(self, n: NavState) -> None:
        with self.lock:
            self.armed, self.mode = n.armed, n.mode

    def status(self) -> Status:
        with self.lock:
            c = self.core
            d: dict[str, Any] = {
                "vehicle": "ardusub-sitl-json", "scenario": self.cfg.scenario.name, "port": self.cfg.port,
                "sitl": list(self.sitl) if self.sitl else None, "steps": c.steps, "resends": c.resends,
                "resets": c.resets, "bad_packets": self.bad_packets, "engaged": c.engaged,
                "position": list(c.state.position),
                "attitude_deg": [math.degrees(a) for a in rb.euler(c.state.q)],
                "sim_time": c.state.t, "collisions": c.collisions, "truth_published": self.published,
                "publish_errors": self.publish_errors, "timing": self.timing.summary(c.state.t),
                "dvl": None if self.dvl is None else {**self.dvl.stats(), "errors": self.dvl_errors}}
        return Status(stamp=time.time(), service=SERVICE, state="running" if self.sitl else "waiting",
                      uptime_s=self.bus.uptime(), details=d)

    def truth(self) -> Truth:
        t = self.core.truth()
        return Truth(stamp=time.time(), position=t.position, velocity=t.velocity, current=t.current,
                     water_velocity=t.water_velocity, collided=self.contact_since_truth or t.collided,
                     armed=self.armed, mode=self.mode, sim_time=t.sim_time, collisions=t.collisions)

    def handle(self, data: bytes, addr: tuple[str, int], arrived: float) -> None:
        try:
            frame = decode_servo(data)
        except FrameError as exc:
            self.bad_packets += 1
            if self.bad_packets <= 10:
                log.warning("packet from %s:%d refused: %s", addr[0], addr[1], exc)
            return
        if self.sitl != addr:
            log.info("SITL at %s:%d (frame rate %d Hz)", addr[0], addr[1], frame.frame_rate)
            self.sitl = addr
        with self.lock:
            if not self.core.engaged and self.armed and self.mode == "GUIDED":
                self.core.engage()
                engaged_now = True
            else:
                engaged_now = False
            reply, started = self.core.on_frame(frame)
        self.sock.sendto(reply, addr)
        self.timing.on_answer(time.monotonic() - arrived, frame.frame_rate)
        self.timing.on_frame(arrived, self.core.state.t, frame.frame_rate)
        self.contact_since_truth = self.contact_since_truth or self.core.in_contact
        if self.dvl is not None and self.core.state.t >= self.next_dvl:
            self.next_dvl = self.core.state.t + DVL_POLL_S
            try:
                self.dvl.serve(dvl_input(self.core), time.time())
            except Exception:  # a DVL fault must not stop the vehicle: count, log, go on
                self.dvl_errors += 1
                if self.dvl_errors <= 10:
                    log.exception("the simulated DVL failed")
        try:
            if engaged_now:
                c = self.core.current_ned()
                self.bus.event("current_set", "water current on: the vehicle is armed in GUIDED; "
                               f"{[round(x, 3) for x in c]} m/s NED at the vehicle",
                               current=[float(x) for x in c])
            if started:
                pos = [round(x, 3) for x in self.core.state.position[: self.core.ndim]]
                self.bus.event("collision", f"collision at {pos} m (collision {self.core.collisions})",
                               level="warning", position=pos, collisions=self.core.collisions)
            if self.core.state.t >= self.next_truth:
                self.bus.publish(keys.truth(self.bus.vehicle), self.truth())
                self.published += 1
                self.contact_since_truth = False
                self.next_truth += 1.0 / self.cfg.truth_hz
                if self.next_truth < self.core.state.t:
                    self.next_truth = self.core.state.t + 1.0 / self.cfg.truth_hz
        except Exception:  # the bus must not stop the vehicle: count, log, go on
            self.publish_errors += 1
            log.exception("publishing truth/event failed")

    def run(self, stop: threading.Event) -> None:
        next_serve = 0.0
        while not stop.is_set():
            try:
                data, addr = self.sock.recvfrom(2048)
            except TimeoutError:
                data = b""
            except OSError as exc:
                log.warning("UDP receive: %s", exc)
                stop.wait(0.05)
                continue
            if data:
                self.handle(data, addr, time.monotonic())
            now = time.monotonic()
            if now >= next_serve:
                next_serve = now + 0.05
                self.bus.serve()


def current_context(sc: Scenario, shape: tuple[int, ...],
                    current_origin: tuple[float, ...] = ()) -> dict[str, Any]:
    """What :func:`sim.currents.make_current` needs beyond the spec, as ``sim.service.build_world``
    gives it on the emulator, in the current field's frame: the derived scenario's map extent moved
    by ``current_origin`` (a double gyre lies on the original map), the 2D vehicle's ``[sim] depth``,
    the geographic origin and a ``grid`` model's file, read here."""
    o = tuple(current_origin) + (0.0,) * (2 - len(current_origin))
    half = sc.cell_size / 2.0
    extent = tuple((sc.origin[i] + o[i] - half, sc.origin[i] + o[i] + (shape[i] - 0.5) * sc.cell_size)
                   for i in range(2))
    gridded = sc.current.model == "grid" and "file" in sc.current.params
    return {"depth": sim_depth(sc), "geo_origin": sc.sim_origin, "extent": extent,
            "grid": load_grid(sc.current.params["file"]) if gridded else None}


def dvl_input(core: FdmCore) -> DvlInput:
    """What the DVL measures of the body now: its NED position, velocity over ground and through
    the water (the current at the body), its heading (the A50 model takes the vehicle level)."""
    s = core.state
    c = core.current_ned()
    v = np.asarray(s.velocity, dtype=float)
    return DvlInput(s.t, np.asarray(s.position, dtype=float), v, v - np.asarray(c), rb.euler(s.q)[2])


def build_dvl(scenario: Path, core: FdmCore, port: int | None) -> DvlServer | None:
    """The simulated A50 of the scenario's ``[sim] dvl_*`` keys on 127.0.0.1 (None without a port)."""
    sc = load_scenario(scenario)
    t = sc.raw.get("sim") or {}
    seed = t.get("seed", 0) if isinstance(t, dict) else 0
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise ScenarioError(f"[sim] seed must be an integer in [0, 2^32), got {seed!r}")
    dev = dvl_device(sc, core.grid, dvl_spec(t if isinstance(t, dict) else {}), seed, port)
    if dev is None:
        return None
    p = port if port is not None else int(t["dvl_port"])
    return DvlServer(dev, port=p)


def build_core(scenario: Path, current_origin: tuple[float, ...] = ()) -> FdmCore:
    """The vehicle of a derived scenario (start at local 0), validated."""
    sc = load_scenario(scenario)
    occ = sc.occupancy()
    grid = ObstacleMap(occ, sc.cell_size, sc.origin, radius=sc.radius)
    try:
        current = make_current(sc.current, sc.ndim, **current_context(sc, occ.shape, current_origin))
        hydro = load_hydro(sc.hydro) if sc.hydro is not None else NOMINAL
    except ValueError as exc:
        raise ScenarioError(str(exc)) from exc
    st = tuple(float(x) for x in sc.start) + (0.0,) * (3 - sc.ndim)
    core = FdmCore(body=rb.Body(hydro=hydro), current=current, grid=grid, ndim=sc.ndim,
                   start=(st[0], st[1], st[2]), current_origin=current_origin)
    if core.blocked_start():
        raise ScenarioError(f"[vehicle] start {list(sc.start)} is in an obstacle or outside the map")
    return core


#: [s] how long the interpreter lets another thread (a Zenoh callback) hold the GIL before the
#: loop gets it back (Python's default 5 ms is two frames at 400 Hz)
SWITCH_INTERVAL = 0.0002


def main(cfg: PhysicsConfig, stop: threading.Event) -> int:
    sys.setswitchinterval(SWITCH_INTERVAL)
    try:
        core = build_core(cfg.scenario, cfg.current_origin)
        dvl = build_dvl(cfg.scenario, core, cfg.dvl_port)
    except (ScenarioError, ValueError, OSError) as exc:
        log.error("%s", exc)
        return 2
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(("127.0.0.1", cfg.port))
    except OSError as exc:
        log.error("cannot listen on UDP 127.0.0.1:%d: %s", cfg.port, exc)
        sock.close()
        if dvl is not None:
            dvl.close()
        return 2
    sock.settimeout(0.1)
    try:
        with open_session(cfg.bus) as session:
            bus = Bus(session, cfg.vehicle, SERVICE)
            phys = JsonPhysics(bus, cfg, core, sock)
            phys.dvl = dvl
            bus.set_status(phys.status)
            sub = subscribe_decoded(session, keys.nav(cfg.vehicle), NavState, phys.on_nav)
            try:
                bus.event("started", f"JSON physics for ArduSub SITL on UDP 127.0.0.1:{cfg.port} "
                          f"({cfg.scenario.name}, {core.ndim}D, current {type(core.current).__name__})"
                          + ("" if dvl is None else f"; DVL A50 on TCP 127.0.0.1:{dvl.port} (seafloor at "
                                                    f"{dvl.device.seabed.floor:g} m)"),
                          **({} if dvl is None else {"dvl_port": dvl.port}))
                phys.run(stop)
                summary = {**phys.timing.summary(core.state.t), "resends": core.resends,
                           "resets": core.resets, "bad_packets": phys.bad_packets, "steps": core.steps}
                log.info("timing: %s", json.dumps(summary))
                if cfg.stats is not None:
                    cfg.stats.write_text(json.dumps(summary, indent=1), encoding="utf-8")
                bus.event("stopped", f"JSON physics stopped after {core.state.t:.1f} s of sim time, "
                          f"{core.steps} frames, {core.collisions} collision(s)")
            finally:
                sub.undeclare()
                bus.close()
    finally:
        sock.close()
        if dvl is not None:
            dvl.close()
    return 0


def parse_args(argv: list[str]) -> tuple[PhysicsConfig, LogOptions]:
    p = argparse.ArgumentParser(prog="python -m sim.json_physics", description=__doc__.split("\n")[0])
    p.add_argument("--scenario", type=Path, required=True, help="the derived scenario (start at local 0)")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--instance", type=int, help="the SITL's -I N: UDP port 9002 + 10 N")
    where.add_argument("--port", type=int, help="the UDP port on 127.0.0.1 SITL sends to")
    p.add_argument("--truth-hz", type=rate(1.0, 400.0), default=20.0, help="Truth publication rate [Hz]")
    p.add_argument("--current-origin", default="", metavar="X,Y[,Z]",
                   help="where local (0, 0) lies in the frame of the scenario's current (the original "
                        "scenario's start; the derived one has it at 0) [m]; default 0")
    p.add_argument("--stats", type=Path, default=None, metavar="FILE",
                   help="write the loop's timing (frames, worst gap, late frames, CPU) as JSON on exit")
    p.add_argument("--dvl-port", type=int, default=None, metavar="PORT",
                   help="serve the simulated DVL A50 on this TCP port of 127.0.0.1 (0: any free one; "
                        "default the scenario's [sim] dvl_port, none without it)")
    a = parse_service(p, SERVICE, argv)
    ns = a.ns
    if ns.dvl_port is not None and not 0 <= ns.dvl_port <= 65535:
        p.error("--dvl-port must be a TCP port in [0, 65535]")
    port = json_port(ns.instance) if ns.instance is not None else ns.port
    if ns.instance is not None and not 0 <= ns.instance <= 6000:
        p.error("--instance must lie in 0..6000")
    if not 1 <= port <= 65535:
        p.error("--port must lie in 1..65535")
    try:
        origin = tuple(float(x) for x in ns.current_origin.split(",")) if ns.current_origin else ()
    except ValueError as exc:
        p.error(f"--current-origin: {exc}")
    if not all(math.isfinite(x) for x in origin) or len(origin) not in (0, 2, 3):
        p.error("--current-origin must be 2 or 3 finite numbers X,Y[,Z] [m]")
    return PhysicsConfig(bus=a.bus, vehicle=a.vehicle, scenario=ns.scenario, port=port,
                         truth_hz=ns.truth_hz, stats=ns.stats, current_origin=origin,
                         dvl_port=ns.dvl_port), a.log

if __name__ == "__main__":
    sys.exit(run_cli(SERVICE, parse_args, main))
