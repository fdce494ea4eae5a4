"""Run the real stack as processes on loopback and watch it through Zenoh, as a user would.

Every process is started with ``subprocess.Popen`` on free 127.0.0.1 ports and stopped by
its pid (SIGINT, then SIGKILL after a grace period). Conditions are polled with deadlines.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import zenoh

from deploy import procs
from deploy.launch_children import ArdusubRun, ardusub_depth, child_commands, child_cwd, scenario_dvl_port
from deploy.launch_supervise import HOLD_DEPTH
from protocol import keys
from protocol import vehicle_session as vs
from protocol.bus import BusConfig, open_session, subscribe_decoded, subscribe_presence
from protocol.codec import ENCODING, decode, encode
from protocol.errors import ProtocolError
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link
from protocol.messages import (
    CurrentEstimate,
    Event,
    Goal,
    Message,
    NavState,
    Plan,
    Setpoint,
    Status,
    Truth,
)
from protocol.net import free_port
from protocol.scenario import load_scenario
from protocol.vehicle_session import VehicleSession
from sitl import ArdusubError
from sitl.process import free_instance
from sitl.setup import prepare, resolve_binary
from sitl.wind import wind_params

ROOT = Path(__file__).resolve().parents[2]
T = TypeVar("T")
#: ArduSub SITL's speed-up while it boots (``Stack(boot_speedup=...)``): GUIDED accepted 4.5 s after
#: the start instead of 30-40 s (measured on 2 shared cores at load 3.5)
BOOT_SPEEDUP = 10.0


def wait_for(pred: Callable[[], T], timeout: float, what: str, period: float = 0.05) -> T:
    """Poll ``pred`` until it returns something truthy; fail after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(period)


def query_status(session: zenoh.Session, vehicle: str, service: str, timeout: float = 5.0) -> Status | None:
    """The Status ``service`` of ``vehicle`` answers on ``uuv/{v}/status/{service}``, or None."""
    for reply in session.get(keys.status(vehicle, service), timeout=timeout):
        if reply.ok is not None:
            try:
                return decode(Status, reply.ok.payload.to_bytes())
            except ProtocolError:
                return None
    return None


def gone(pid: int) -> bool:
    """Whether process ``pid`` has exited (a zombie counts as gone)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # a zombie child of the (exited) launcher is reaped by init; treat it as gone
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] == "Z"
    except FileNotFoundError:
        return True


def scenario_toml(*, size: list[int], obstacles: list[list[int]], start: list[float],
                  current_speed: float, direction_deg: float, elevation_deg: float = 0.0,
                  model: str = "uniform", compensation: bool = True, speed: float = 1.0,
                  goal: list[float] | None = None, extra: str = "",
                  velocity_semantics: str | None = None, map_origin: list[float] | None = None) -> str:
    """A scenario file's text; ``velocity_semantics`` None = the default vehicle (over_ground),
    ``map_origin`` [m] the local position of cell 0 (None: all 0)."""
    semantics = [] if velocity_semantics is None else [f'velocity_semantics = "{velocity_semantics}"']
    origin = [] if map_origin is None else [f"origin = {map_origin}"]
    lines = [
        "[map]", f"size = {size}", f"obstacles = {obstacles}", "cell_size = 1.0", *origin, "",
        "[vehicle]", f"start = {start}", f"speed = {speed}", "max_speed = 2.0", *semantics, "",
        "[current]", f'model = "{model}"', f"speed = {current_speed}",
        f"direction_deg = {direction_deg}", f"elevation_deg = {elevation_deg}", "",
        "[controller]", f"compensation = {'true' if compensation else 'false'}", "",
    ]
    if goal is not None:
        lines += ["[goal]", f"position = {goal}", ""]
    return "\n".join(lines) + extra


@dataclass
class Record:
    """Everything seen on the bus, appended from Zenoh callbacks."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    events: list[Event] = field(default_factory=list)
    plans: list[Plan] = field(default_factory=list)
    truth: list[Truth] = field(default_factory=list)
    nav: list[NavState] = field(default_factory=list)
    current: list[CurrentEstimate] = field(default_factory=list)
    setpoints: list[tuple[float, Setpoint]] = field(default_factory=list)  # (rx monotonic, msg)
    alive: set[str] = field(default_factory=set)

    def snapshot(self, name: str) -> list[Any]:
        with self.lock:
            return list(getattr(self, name))


def ardusub_binary() -> Path | None:
    """``$ARDUSUB_SITL`` when it names an executable, else None (the tests skip)."""
    try:
        return resolve_binary(None)
    except ArdusubError:
        return None


class Stack:
    """Router, services and simulator of one vehicle, as child processes.

    ``sitl="ardusub"``: the vehicle is the ArduSub SITL binary (``ardusub``, default
    ``$ARDUSUB_SITL``) plus its truth bridge (process ``sim``), started the way ``deploy.launch
    --sitl ardusub`` starts them; positions on the bus are then in the vehicle's local frame, where
    the scenario's start is (0, 0) (:meth:`to_local`). ``physics="json"``: SITL on the project's
    physics (``python -m sim.json_physics`` as process ``sim``), as ``deploy.launch --physics json``.

    ``pilot=True`` gives the simulator a ground station's endpoint (``--gcs``); :attr:`pilot_url`
    is where a :class:`tests.support.pilot.Pilot` connects, to the simulator or to ArduSub SITL's
    SERIAL2 (which :class:`SitlLink` also uses: one client at a time).

    ``boot_speedup`` (ArduSub SITL on its own physics only): the SITL boots at that speed-up (its
    ``--speedup``), and :func:`engage_at_start` sets ``SIM_SPEEDUP`` back to ``speedup`` once the
    vehicle is GUIDED and armed, before any mission: its EKF takes 30-40 s of SITL time to accept
    GUIDED, while the services run on wall time (docs/ardusub.md, "Its tests").
    :attr:`sim_speedup` is the speed-up the SITL runs at now.
    """

    def __init__(self, tmp: Path, scenario: Path, *, vehicle: str = "uuv1", sitl: str = "sim",
                 ardusub: Path | None = None, speedup: float = 1.0, pilot: bool = False,
                 physics: str = "sitl", boot_speedup: float | None = None) -> None:
        self.tmp = tmp
        self.scenario = scenario
        self.vehicle = vehicle
        self.sitl = sitl
        self.ardusub: ArdusubRun | None = None
        self.speedup = speedup
        self.sim_speedup = speedup if boot_speedup is None else boot_speedup
        if boot_speedup is not None and (sitl != "ardusub" or physics != "sitl"):
            raise ValueError("boot_speedup is ArduSub SITL's on its own physics "
                             "(sitl='ardusub', physics='sitl')")
        if sitl == "ardusub":
            sc = load_scenario(scenario)
            setup = prepare(sc.raw, scenario.parent, tmp / "ardusub", instance=free_instance(), name=sc.name,
                            physics=physics)
            # as deploy.launch runs it: the current field placed by the start, the scenario's DVL A50
            self.ardusub = ArdusubRun(binary=resolve_binary(ardusub), setup=setup, speedup=self.sim_speedup,
                                      start=tuple(sc.start),
                                      dvl_port=scenario_dvl_port(sc) if physics == "json" else None)
            self.start_position = sc.start
        elif sitl != "sim":
            raise ValueError(f"sitl must be 'sim' or 'ardusub', got {sitl!r}")
        self.port = free_port()
        self.mavlink_port = free_port(socket.SOCK_DGRAM)
        self.gcs_port = free_port(socket.SOCK_DGRAM) if pilot and self.ardusub is None else None
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.logs: dict[str, Any] = {}
        self.rec = Record()
        self.session: zenoh.Session | None = None
        self._subs: list[Any] = []
        self.extra: dict[str, list[str]] = {}
        self.env: dict[str, dict[str, str]] = {}  # extra environment variables per process

    # ----------------------------------------------------------------- processes
    def command(self, name: str) -> list[str]:
        """The same command line ``deploy.launch`` uses for ``name``, plus ``extra[name]``."""
        cmds = dict(child_commands(load_scenario(self.scenario), endpoint=self.endpoint,
                                   vehicle=self.vehicle, mavlink_port=self.mavlink_port,
                                   listen=self.endpoint, state_dir=self.tmp, ardusub=self.ardusub,
                                   gcs=self.gcs_urls))
        if name not in cmds:
            raise ValueError(name)
        return cmds[name] + self.extra.get(name, [])

    @property
    def gcs_urls(self) -> tuple[str, ...]:
        """The simulator's ``--gcs`` endpoints (``pilot=True``: one, UDP)."""
        return () if self.gcs_port is None else (f"udpin:127.0.0.1:{self.gcs_port}",)

    @property
    def pilot_url(self) -> str:
        """A ground station's connection string: the simulator's ``--gcs`` port (``pilot=True``) or
        ArduSub SITL's SERIAL2."""
        if self.ardusub is not None:
            return f"tcp:127.0.0.1:{self.ardusub.setup.serial2}"
        if self.gcs_port is None:
            raise ValueError("Stack(..., pilot=True) gives the simulator a ground station's endpoint")
        return f"udpout:127.0.0.1:{self.gcs_port}"

    def start(self, *names: str) -> None:
        for name in names:
            env = {**os.environ, "PYTHONUNBUFFERED": "1", **self.env.get(name, {})}
            assert name not in self.procs or self.procs[name].poll() is not None, f"{name} running"
            if name == "ardusub" and self.ardusub is not None:  # the launcher's way: once its ports listen
                sitl = self.ardusub.process(self.command(name), self.tmp / f"{name}.log").start()
                assert sitl.proc is not None and sitl.log is not None
                self.procs[name], self.logs[name] = sitl.proc, sitl.log
                continue
            log = open(self.tmp / f"{name}.log", "ab")
            self.logs[name] = log
            self.procs[name] = subprocess.Popen(self.command(name), stdout=log, stderr=subprocess.STDOUT,
                                                cwd=child_cwd(name, self.ardusub), env=env)

    def start_all(self) -> None:
        vehicle = ("ardusub", "sim") if self.ardusub else ("sim",)
        if self.ardusub is not None and self.ardusub.setup.physics == "json":
            vehicle = ("sim", "ardusub")  # the physics listens before the firmware's first frame
        self.start("router", "planner", "estimator", "controller", *vehicle)

    def stop(self, name: str, sig: int = signal.SIGINT, grace: float = 10.0) -> int | None:
        p = self.procs.get(name)
        if p is None:
            return None
        rc = procs.stop(p, grace, sig)
        log = self.logs.pop(name, None)
        if log:
            log.close()
        return rc

    def kill(self, name: str) -> None:
        self.stop(name, sig=signal.SIGKILL)

    def pid(self, name: str) -> int:
        return self.procs[name].pid

    def pause(self, name: str) -> None:
        """SIGSTOP ``name`` (a hung process: sockets open, nothing sent)."""
        self.procs[name].send_signal(signal.SIGSTOP)

    def resume(self, name: str) -> None:
        """SIGCONT ``name`` after :meth:`pause`."""
        p = self.procs.get(name)
        if p is not None and p.poll() is None:
            p.send_signal(signal.SIGCONT)

    def stop_all(self) -> None:
        for name in ("sim", "ardusub", "controller", "estimator", "planner", "router"):
            self.stop(name)

    def log_text(self, name: str) -> str:
        path = self.tmp / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def check_running(self) -> None:
        for name, p in self.procs.items():
            if name in self.logs and p.poll() is not None:
                raise AssertionError(f"{name} died with {p.returncode}:\n{self.log_text(name)[-3000:]}")

    # ----------------------------------------------------------------- bus
    def connect(self, credentials: Path | None = None) -> zenoh.Session:
        """Open the observing session (with ``credentials``, a ``user:password`` file, for an
        authenticating router)."""
        self.session = open_session(BusConfig(connect=(self.endpoint,), credentials_file=credentials))
        r, v, s = self.rec, self.vehicle, self.session

        def sub(key: str, cls: type[Message], sink: Callable[[Any], None]) -> None:
            self._subs.append(subscribe_decoded(s, key, cls, sink, lock=r.lock))

        sub(keys.event(v), Event, r.events.append)
        sub(keys.plan(v), Plan, r.plans.append)
        sub(keys.truth(v), Truth, r.truth.append)
        sub(keys.current(v), CurrentEstimate, r.current.append)
        sub(keys.nav(v), NavState, r.nav.append)
        sub(keys.setpoint(v), Setpoint, lambda m: r.setpoints.append((time.monotonic(), m)))

        self._subs.append(subscribe_presence(s, keys.alive_all(v), r.alive, r.lock))
        return self.session

    def put(self, key: str, payload: bytes, encoding: str = ENCODING) -> None:
        assert self.session is not None
        self.session.put(key, payload, encoding=zenoh.Encoding(encoding),
                         congestion_control=zenoh.CongestionControl.BLOCK)

    def send_goal(self, position: list[float], goal_id: str, speed: float | None = None) -> None:
        self.put(keys.goal(self.vehicle),
                 encode(Goal(stamp=time.time(), position=tuple(position), id=goal_id, speed=speed)))

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self._subs.clear()
        if self.session is not None:
            self.session.close()
            self.session = None

    # ----------------------------------------------------------------- waiting
    def wait_alive(self, names: tuple[str, ...] = ("planner", "estimator", "controller", "sim"),
                   timeout: float = 120.0) -> None:
        def ok() -> bool:
            self.check_running()
            with self.rec.lock:
                return set(names) <= self.rec.alive
        wait_for(ok, timeout, f"liveliness of {names}")

    def wait_nav(self, timeout: float = 30.0) -> NavState:
        def got() -> NavState | None:
            self.check_running()
            navs = self.rec.snapshot("nav")
            return navs[-1] if navs else None
        nav = wait_for(got, timeout, "navigation from the controller")
        if "sim" in self.procs:
            self.wait_vehicle_ready(timeout)
        return nav

    def wait_vehicle_ready(self, timeout: float = 30.0) -> None:
        """Until the simulated vehicle has a position estimate (its status ``ekf_ready``; GUIDED
        is refused before, as ArduSub refuses it until its EKF has a position), as an operator
        waits for the EKF before sending a goal."""
        def ready() -> bool:
            self.check_running()
            st = self.query_status("sim", timeout=2.0)
            return st is not None and bool(st.details.get("ekf_ready", True))
        wait_for(ready, timeout, "the simulated vehicle's EKF (status ekf_ready)", period=0.2)

    def wait_event(self, kind: str, goal_id: str | None = None, timeout: float = 60.0,
                   since: int = 0) -> Event:
        def find() -> Event | None:
            self.check_running()
            for e in self.rec.snapshot("events")[since:]:
                if e.kind == kind and (goal_id is None or e.goal_id == goal_id):
                    return e
            return None
        return wait_for(find, timeout, f"event {kind} for goal {goal_id}")

    def query_status(self, service: str, timeout: float = 5.0) -> Status | None:
        """The Status ``service`` answers on ``uuv/{v}/status/{service}``, or None."""
        assert self.session is not None
        return query_status(self.session, self.vehicle, service, timeout)

    def events_for(self, goal_id: str) -> list[Event]:
        return [e for e in self.rec.snapshot("events") if e.goal_id == goal_id]

    def track_between(self, t0: float, t1: float) -> list[tuple[float, ...]]:
        return [t.position for t in self.rec.snapshot("truth") if t0 <= t.stamp <= t1]


def track_length(track: list[tuple[float, ...]]) -> float:
    return sum(math.dist(a, b) for a, b in zip(track, track[1:], strict=False))


# ------------------------------------------------------------------ ArduSub SITL helpers
def to_local(st: Stack, position: list[float] | tuple[float, ...]) -> list[float]:
    """A scenario position in the vehicle's local frame (ArduSub: minus the start; sim: as is)."""
    if st.ardusub is None:
        return list(position)
    return [float(p) - s for p, s in zip(position, st.start_position, strict=True)]


class SitlLink:
    """A MAVLink connection to a spare serial port of the ArduSub SITL (SERIAL2, TCP 5763+10N),
    as system ``sysid``: PARAM_SET of the simulator's parameters, or a ground station's
    heartbeat (sysid 255 = ArduSub's MAV_GCS_SYSID). What the vehicle sends is read by
    :class:`protocol.vehicle_session.VehicleSession` (:meth:`pump`)."""

    def __init__(self, st: Stack, *, sysid: int = 253, timeout: float = 10.0) -> None:
        assert st.ardusub is not None
        port = st.ardusub.setup.serial2
        component = ml_comp.GROUND_STATION_COMPONENT
        self.conn = ml_link.connect(f"tcp:127.0.0.1:{port}", source_system=sysid, source_component=component)
        self.session = VehicleSession(source_system=sysid, source_component=component)
        deadline = time.monotonic() + timeout
        while self.session.target_system is None:
            if time.monotonic() > deadline:
                self.close()
                raise AssertionError(f"no HEARTBEAT from the SITL on TCP {port}")
            self.pump()
        self.target = (self.session.target_system, self.session.target_component)

    def pump(self, timeout: float = 0.2) -> list[vs.Event]:
        """What the next message from the SITL (waited for at most ``timeout`` [s]) means."""
        msg = self.conn.recv_match(blocking=True, timeout=timeout)
        return [] if msg is None else self.session.handle(msg, time.monotonic())

    def heartbeat(self) -> None:
        self.conn.mav.send(ml_comp.ground_station_heartbeat())

    def set_params(self, params: dict[str, float], timeout: float = 10.0) -> None:
        """PARAM_SET each of ``params`` until the SITL echoes the value."""
        pending = dict(params)
        deadline = time.monotonic() + timeout
        while pending:
            for name, value in pending.items():
                self.conn.mav.send(ml_comp.param_set(*self.target, name, value))
            until = time.monotonic() + 1.0
            while pending and time.monotonic() < until:
                for ev in self.pump():
                    if (isinstance(ev, vs.ParamValue) and ev.name in pending
                            and abs(ev.value - pending[ev.name]) < 1e-4):
                        del pending[ev.name]
            if time.monotonic() > deadline:
                raise AssertionError(f"SITL did not take {pending}")

    def drain(self) -> None:
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            self.session.handle(msg, time.monotonic())

    def close(self) -> None:
        try:
            self.conn.close()
        except (OSError, AttributeError):
            pass


def set_current(st: Stack, speed: float, direction_deg: float, timeout: float = 15.0) -> None:
    """The ArduSub SITL's water current by PARAM_SET (SIM_WIND_*), at run time; waits until the
    truth bridge reports it."""
    link = SitlLink(st)
    try:
        link.set_params({k: v for k, v in wind_params("uniform", speed, direction_deg).items()
                         if k in ("SIM_WIND_SPD", "SIM_WIND_DIR")})
    finally:
        link.close()
    want = (speed * math.cos(math.radians(direction_deg)), speed * math.sin(math.radians(direction_deg)))

    def on() -> bool:
        truth = st.rec.snapshot("truth")
        return bool(truth) and math.dist(truth[-1].current[:2], want) < 0.01
    wait_for(on, timeout, f"the truth bridge to report the current {speed} m/s towards {direction_deg} deg")


def set_current_3d(st: Stack, speed: float, direction_deg: float, elevation_deg: float,
                   timeout: float = 15.0) -> None:
    """:func:`set_current` with a vertical part (a 3D scenario): SIM_WIND_SPD/DIR/DIR_Z by PARAM_SET,
    ``elevation_deg`` positive down (:func:`sitl.wind.wind_params`); waits until the truth bridge
    reports the (north, east, down) current."""
    link = SitlLink(st)
    try:
        link.set_params({k: v for k, v in wind_params("uniform", speed, direction_deg, elevation_deg,
                                                         ndim=3).items()
                         if k in ("SIM_WIND_SPD", "SIM_WIND_DIR", "SIM_WIND_DIR_Z")})
    finally:
        link.close()
    a, e = math.radians(direction_deg), math.radians(elevation_deg)
    want = (speed * math.cos(e) * math.cos(a), speed * math.cos(e) * math.sin(a), speed * math.sin(e))

    def on() -> bool:
        truth = st.rec.snapshot("truth")
        return bool(truth) and len(truth[-1].current) == 3 and math.dist(truth[-1].current, want) < 0.01
    wait_for(on, timeout, f"the truth bridge to report the current {speed} m/s towards {direction_deg} deg, "
                          f"{elevation_deg} deg down")


def set_sim_speedup(st: Stack, speedup: float) -> None:
    """ArduSub SITL's speed-up by PARAM_SET of ``SIM_SPEEDUP`` (SITL's own physics), at run time;
    returns once the SITL echoes it (libraries/SITL/SIM_Aircraft.cpp applies it at its next step)."""
    if st.ardusub is None or st.ardusub.setup.physics != "sitl":
        raise ValueError("SIM_SPEEDUP is ArduSub SITL's on its own physics")
    link = SitlLink(st)
    try:
        link.set_params({"SIM_SPEEDUP": speedup})
    finally:
        link.close()
    st.sim_speedup = speedup


def engage_at_start(st: Stack, goal_id: str = "hold", timeout: float = 120.0) -> None:
    """ArduSub SITL: a goal where the vehicle is, so that the controller engages it (GUIDED is
    refused for ~30-40 s after boot), then wait for GUIDED + armed and for the truth bridge's
    current. A SITL booted faster than :attr:`Stack.speedup` (``boot_speedup``,
    :func:`set_sim_speedup`) is set back to it once engaged. A 2D scenario on ArduSub is flown at
    its ``[sim] depth`` (the controller's ``--depth``): the vehicle, booted at the surface, dives
    there while it holds; this waits until it is within ``HOLD_DEPTH`` (0.2 m) of it, as the launcher does."""
    sc = load_scenario(st.scenario)
    nav = st.wait_nav(timeout=timeout)
    st.send_goal(list(nav.position[: sc.ndim]), goal_id)

    def engaged() -> bool:
        st.check_running()
        navs = st.rec.snapshot("nav")
        return bool(navs) and navs[-1].armed and navs[-1].mode == "GUIDED"
    wait_for(engaged, timeout, "the vehicle GUIDED and armed")
    if st.ardusub is not None and st.sim_speedup != st.speedup:
        set_sim_speedup(st, st.speedup)
    depth = ardusub_depth(sc) if st.ardusub is not None else None
    if depth is not None:
        def at_depth() -> bool:
            st.check_running()
            navs = st.rec.snapshot("nav")
            return bool(navs) and abs(navs[-1].position[2] - depth) < HOLD_DEPTH
        wait_for(at_depth, 60.0, f"the vehicle at its [sim] depth {depth:g} m")


@contextlib.contextmanager
def running(tmp: Path, scenario: Path, *, extra: dict[str, list[str]] | None = None,
            **kw: Any) -> Iterator[Stack]:
    """The whole stack started, connected and with navigation flowing; every process stopped
    (by pid) on exit. ``extra``: more command-line options per process (Stack.extra)."""
    st = Stack(tmp, scenario, **kw)
    st.extra.update(extra or {})
    try:
        st.start_all()
        st.connect()
        st.wait_alive()
        st.wait_nav()
        yield st
    finally:
        st.close()
        st.stop_all()
