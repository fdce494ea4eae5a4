"""The planner service: Zenoh in, :class:`MissionPlanner` decisions, Zenoh out.

    python -m services.planner (--map FILE | --scenario FILE) [--cell-size M] [--speed M/S]
                               [--map-origin N,E[,D] | --map-origin-geo LAT,LON[,DEPTH]]
                               [--smooth] [--deviation M] [--tolerance M] [--state-file F]
                               [--radius M] [--clearance M] [--cost C] [--field-bias]
                               [zenoh options]

Data flow: ``uuv/{v}/goal``, ``uuv/{v}/map``, ``uuv/{v}/nav``, ``uuv/{v}/origin`` and
``uuv/{v}/current`` (the estimate, for time / energy plans) and ``uuv/{v}/current_field`` (a
CurrentField, used instead of the estimate while valid; its own input limit, ``FIELD_MAX_PAYLOAD``) samples
land in the Bus inbox; the loop decodes them (``protocol.codec``), hands them to the
MissionPlanner and publishes its plans on ``uuv/{v}/plan`` and events on ``uuv/{v}/event``.
The planner acts on no other service's events: it learns of arrival from ``uuv/{v}/nav``
(docs/security.md).
The current plan is re-sent every ``--republish`` seconds so a controller that starts late
or reconnects gets it. A message never stops the service: a decode error becomes a
``goal_rejected`` / ``map_rejected`` / warning event.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from protocol import keys
from protocol.bus import (
    Bus,
    BusConfig,
    Inbound,
    LogOptions,
    configure_logging,
    open_session,
    parse_service,
)
from protocol.cli_args import integer, non_negative, positive
from protocol.codec import MAX_PAYLOAD, decode
from protocol.errors import ProtocolError
from protocol.mapfile import MapFileError, load_map
from protocol.messages import (
    ARRIVAL_TOLERANCE,
    FIELD_MAX_PAYLOAD,
    MAP_UPDATE_CHUNK,
    PLAN_COSTS,
    Cancel,
    CurrentEstimate,
    CurrentField,
    Goal,
    MapUpdate,
    NavState,
    Notice,
    Origin,
    Plan,
    Status,
    unknown_fields,
)
from protocol.scenario import ScenarioError, load_scenario
from services.planner import kernels
from services.planner.mission import MissionPlanner, PlannerSettings

log = logging.getLogger("services.planner")
SERVICE = "planner"
#: [s] a goal, cancel or map update waits this long for room in a full inbox (back-pressure on its
#: sender) before it is dropped; a drop is reported as an ``error`` event, never silent
COMMAND_WAIT = 10.0
DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "demo.toml"


@dataclass(frozen=True, slots=True, kw_only=True)
class PlannerConfig:
    bus: BusConfig
    vehicle: str
    occupancy: np.ndarray
    settings: PlannerSettings
    state_file: Path | None
    republish: float  # [s]
    max_payload: int  # [bytes]


def parse_args(argv: list[str]) -> PlannerConfig:
    """The planner's options (and ``--config`` file) as a typed configuration."""
    return parse_cli(argv)[0]


def parse_cli(argv: list[str]) -> tuple[PlannerConfig, LogOptions]:
    """:func:`parse_args` and the logging options; logging is configured (the map is loaded
    while parsing)."""
    p = argparse.ArgumentParser(prog="python -m services.planner",
                                description="CBNNP planner service (see also: plan --help)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--map", type=Path, help="map file (.npy, .map, .3dmap)")
    src.add_argument("--scenario", type=Path,
                     help=f"scenario TOML (map, cell size, speed); default {DEFAULT_SCENARIO.name} "
                          "when neither --map nor --scenario is given")
    p.add_argument("--cell-size", type=positive, default=None, help="[m] per cell (default 1, or scenario)")
    p.add_argument("--speed", type=positive, default=None, help="default |v_d| [m/s]")
    p.add_argument("--max-speed", type=positive, default=None, help="fastest goal speed accepted [m/s]")
    p.add_argument("--smooth", action="store_true", help="any-angle line-of-sight smoothing")
    p.add_argument("--radius", type=non_negative, default=None,
                   help="[m] the hull's circumscribed radius: the map is inflated by radius + clearance "
                        "(default: the scenario's [vehicle] radius, else 0)")
    p.add_argument("--clearance", type=non_negative, default=None,
                   help="[m] margin kept beyond the radius (default: the scenario's [planner] "
                        "clearance, else 0)")
    p.add_argument("--cost", choices=PLAN_COSTS, default=PlannerSettings.__dataclass_fields__["cost"].default,
                   help="planning cost of a goal without one: distance (the shortest path), time (the "
                        "fastest in the estimated current) or energy (docs/planner.md) (default %(default)s)")
    p.add_argument("--field-bias", action="store_true",
                   help="correct a CurrentField (uuv/{v}/current_field) by the uniform difference between "
                        "the current estimate and the field at the vehicle: a forecast's bias "
                        "(docs/planner.md)")
    p.add_argument("--deviation", type=positive, default=1.0, help="re-plan beyond this distance [m]")
    p.add_argument("--tolerance", type=positive, default=ARRIVAL_TOLERANCE,
                   help="the goal is reached within this distance of the plan's end [m]; the "
                        "controller's --tolerance (default %(default)s)")
    org = p.add_mutually_exclusive_group()
    org.add_argument("--map-origin", default=None, metavar="N,E[,D]",
                     help="[m] local NED position of map cell 0 (overrides the scenario's [map] origin)")
    org.add_argument("--map-origin-geo", default=None, metavar="LAT,LON[,DEPTH]",
                     help="[deg, deg, m] georeference map cell 0 (the vehicle's EKF origin, "
                          "uuv/{v}/origin, then places the map)")
    p.add_argument("--state-file", type=Path, default=None, help="persist the current goal here")
    p.add_argument("--republish", type=positive, default=1.0, help="re-send the plan every S seconds")
    p.add_argument("--max-payload", type=integer(1024, 1 << 28, "bytes"), default=MAX_PAYLOAD,
                   help="input size limit [bytes]")
    p.add_argument("--compile-above", type=integer(0, 1 << 62, "cells"), metavar="CELLS",
                   default=kernels.DEFAULT_COMPILE_ABOVE,
                   help="a map of more cells plans with the numba-compiled kernels, loaded in the background "
                        "at boot; a smaller one with the plain kernels, numba never imported (default "
                        "%(default)s; docs/planner.md, \"Cold start and memory\")")
    a = parse_service(p, SERVICE, _join_vectors(argv))
    ns = a.ns
    configure_logging(SERVICE, a.log.level, json=a.log.json, vehicle=a.vehicle)
    cell, speed, vmax, radius, clearance = 1.0, 1.0, 2.0, 0.0, 0.0
    origin: tuple[float, ...] | None = None
    origin_geo: tuple[float, ...] | None = None
    try:
        if ns.scenario is None and ns.map is None:
            ns.scenario = DEFAULT_SCENARIO
            log.info("no --map or --scenario: using %s", DEFAULT_SCENARIO)
        if ns.scenario is not None:
            sc = load_scenario(ns.scenario)
            occ = sc.occupancy()
            cell, speed, vmax = sc.cell_size, sc.speed, sc.max_speed
            radius, clearance = sc.radius, sc.clearance
            if sc.origin_geo is not None:
                origin_geo = sc.origin_geo
            else:
                origin = sc.origin
        else:
            occ = load_map(ns.map)
    except (ScenarioError, MapFileError) as exc:
        p.error(str(exc))
    if ns.map_origin is not None:
        origin, origin_geo = _numbers(p, "--map-origin", ns.map_origin, (occ.ndim,)), None
    elif ns.map_origin_geo is not None:
        origin_geo = _numbers(p, "--map-origin-geo", ns.map_origin_geo, (2, 3) if occ.ndim == 3 else (2,))
        origin = None
        if not (-89.0 <= origin_geo[0] <= 89.0 and -180.0 <= origin_geo[1] <= 180.0):
            p.error("--map-origin-geo: latitude must lie within +-89 and longitude within +-180 degrees")
    # the vehicle's size: the map as received -> the configuration space the field is built on
    radius = radius if ns.radius is None else ns.radius
    clearance = clearance if ns.clearance is None else ns.clearance
    settings = PlannerSettings(
        cell_size=ns.cell_size or cell, speed=ns.speed or speed, max_speed=ns.max_speed or vmax,
        smooth=ns.smooth, cost=ns.cost, field_bias=ns.field_bias, deviation=ns.deviation,
        tolerance=ns.tolerance, origin=origin,
        origin_geo=origin_geo, radius=radius, clearance=clearance, compile_above=ns.compile_above,
    )
    cfg = PlannerConfig(bus=a.bus, vehicle=a.vehicle,
                        occupancy=occ, settings=settings, state_file=ns.state_file,
                        republish=ns.republish, max_payload=ns.max_payload)
    return cfg, a.log


def _join_vectors(argv: list[str]) -> list[str]:
    """``--map-origin -3,4`` -> ``--map-origin=-3,4`` (argparse takes ``-3,4`` for an option)."""
    out: list[str] = []
    it = iter(argv)
    for a in it:
        nxt = next(it, None) if a in ("--map-origin", "--map-origin-geo") else None
        out.append(a if nxt is None else f"{a}={nxt}")
    return out


def _numbers(p: argparse.ArgumentParser, option: str, text: str, dims: tuple[int, ...]) -> tuple[float, ...]:
    """``"1,2.5"`` -> (1.0, 2.5); an argparse error unless finite and ``len in dims``."""
    try:
        vals = tuple(float(t) for t in text.split(","))
    except ValueError:
        p.error(f"{option} {text!r} is not a comma-separated list of numbers")
    if len(vals) not in dims or not all(math.isfinite(v) for v in vals):
        p.error(f"{option} {text!r}: give {' or '.join(map(str, dims))} finite numbers for this map")
    return vals


class PlannerService:
    """The adapter: one Bus, one MissionPlanner."""

    def __init__(self, bus: Bus, cfg: PlannerConfig) -> None:
        self.bus = bus
        self.cfg = cfg
        self.core = MissionPlanner(cfg.occupancy, cfg.settings, vehicle=cfg.vehicle, clock=time.perf_counter)
        self.v = cfg.vehicle
        self._warned: set[str] = set()
        self._last_republish = 0.0
        self._pending_recovery: Goal | None = None
        self._persisted: dict[str, object] | None = None  # what the state file holds
        self.errors = 0
        self._dropped = 0  # bus drops already reported

    def status(self) -> Status:
        a = self.core.active
        return Status(stamp=time.time(), service=SERVICE, state="planning" if a else "idle",
                      uptime_s=self.bus.uptime(),
                      details={"goal_id": a.goal_id if a else None,
                               "goal": list(a.goal.position) if a else None,
                               "plan_seq": a.seq if a else None,
                               "map_shape": list(self.core.occ.shape),
                               "obstacles": int(np.count_nonzero(self.core.cspace.raw)),
                               "inflated": int(np.count_nonzero(self.core.occ)),
                               "radius": self.cfg.settings.radius,
                               "clearance": self.cfg.settings.clearance,
                               "cell_size": self.cfg.settings.cell_size,
                               "origin": list(self.core.origin) if self.core.origin is not None else None,
                               "origin_geo": (list(self.cfg.settings.origin_geo)
                                              if self.cfg.settings.origin_geo is not None else None),
                               "kernels": kernels.status(),
                               "current_field": self._field_status(),
                               "errors": self.errors, "dropped": self.bus.dropped, **self.core.stats})

    def _field_status(self) -> dict[str, object] | None:
        f = self.core.cfield
        if f is None:
            return None
        return {"id": f.id, "source": f.source, "stamp": f.stamp, "valid_until": f.valid_until}

    def start(self) -> None:
        for key, tag, block in ((keys.goal(self.v), "goal", COMMAND_WAIT),
                                (keys.map_update(self.v), "map", COMMAND_WAIT),
                                (keys.cancel(self.v), "cancel", COMMAND_WAIT),
                (keys.current_field(self.v), "current_field", COMMAND_WAIT),
                                (keys.nav(self.v), "nav", 0.0), (keys.origin(self.v), "origin", 0.0),
                                (keys.current(self.v), "current", 0.0)):
            self.bus.subscribe(key, tag, block=block)
        self._recover()

    # ----------------------------------------------------------------- inputs
    def handle(self, item: Inbound) -> None:
        # the time the sample arrived, not the time it is handled: under a flood the inbox lags,
        # and a goal judged at handling time would find the vehicle position (the latest nav
        # handled, received before it) too old and wait, be replaced and refused
        now = item.received
        try:
            if item.tag == "goal":
                self._on_goal(item, now)
            elif item.tag == "map":
                self._on_map(item, now)
            elif item.tag == "cancel":
                self._on_cancel(item, now)
            elif item.tag == "nav":
                self._emit(self.core.handle_nav(decode(NavState, item.payload), now))
            elif item.tag == "origin":
                self._emit(self.core.handle_origin(decode(Origin, item.payload), now))
            elif item.tag == "current":
                self._emit(self.core.handle_current(decode(CurrentEstimate, item.payload), now))
            elif item.tag == "current_field":
                self._on_field(item, now)
        except ProtocolError as exc:
            self.errors += 1
            if item.tag in ("nav", "origin", "current"):
                self._warn_once(f"bad-{item.tag}", f"ignoring a malformed {item.tag} message: {exc}")
        except Exception as exc:  # the service never dies from a message
            self.errors += 1
            log.exception("while handling %s", item.tag)
            self.bus.event("error", f"internal error while handling {item.tag}: {exc}", level="error")

    def _on_goal(self, item: Inbound, now: float) -> None:
        try:
            goal = decode(Goal, item.payload, now=now, max_bytes=self.cfg.max_payload)
        except ProtocolError as exc:
            self.core.stats["rejected"] += 1
            self.bus.event("goal_rejected", f"{exc}", level="warning",
                           field=exc.field)
            return
        self._warn_unknown(Goal, item.payload, now)
        old = self._pending_recovery
        if old is not None:  # a new goal replaces the one still waiting to be re-adopted
            self._pending_recovery = None
            self.bus.event("goal_cancelled", f"recovered goal {old.id} replaced by a new goal",
                           goal_id=old.id)
        self._emit(self.core.handle_goal(goal, now))
        self._persist()

    def _on_cancel(self, item: Inbound, now: float) -> None:
        try:
            msg = decode(Cancel, item.payload, now=now, max_bytes=self.cfg.max_payload)
        except ProtocolError as exc:
            self.bus.event("warning", f"cancel ignored: {exc}", level="warning", field=exc.field)
            return
        self._emit(self.core.handle_cancel(msg, now))
        self._persist()

    def _on_field(self, item: Inbound, now: float) -> None:
        try:
            msg = decode(CurrentField, item.payload, max_bytes=max(FIELD_MAX_PAYLOAD, self.cfg.max_payload))
        except ProtocolError as exc:
            self.bus.event("current_field", f"current field refused: {exc}; nothing changed", level="warning",
                           field=exc.field, accepted=False)
            return
        self._emit(self.core.handle_field(msg, now))

    def _on_map(self, item: Inbound, now: float) -> None:
        try:
            upd = decode(MapUpdate, item.payload, now=now, max_bytes=self.cfg.max_payload)
        except ProtocolError as exc:
            hint = (f"; split the change into MapUpdates of at most {MAP_UPDATE_CHUNK} positions "
                    "(uuv map add --file does)" if len(item.payload) > self.cfg.max_payload else "")
            self.bus.event("map_rejected", f"{exc}{hint}", level="warning", field=exc.field)
            return
        self._emit(self.core.handle_map(upd, now))

    def _warn_unknown(self, cls: type[Goal], payload: bytes, now: float) -> None:
        from protocol.codec import decode_dict

        try:
            extra = unknown_fields(cls, decode_dict(payload, allow_json=True))
        except ProtocolError:
            return
        for f in extra:
            self._warn_once(f"unknown-{f}", f"ignoring unknown Goal field '{f}'")

    def _warn_once(self, key: str, message: str) -> None:
        if key in self._warned or len(self._warned) > 1000:
            return
        self._warned.add(key)
        self.bus.event("warning", message, level="warning")

    # ----------------------------------------------------------------- outputs
    def _emit(self, outs: list[Notice | Plan]) -> None:
        self._persist()  # write-ahead: a goal announced as accepted survives a crash
        for o in outs:
            if isinstance(o, Plan):
                self.bus.publish(keys.plan(self.v), o, reliable=True)
                self._last_republish = time.monotonic()
            else:
                self.bus.event(o.kind, o.message, level=o.level, goal_id=o.goal_id, **o.data)

    def tick(self) -> None:
        """Periodic work: re-send the current plan for late joiners."""
        self._emit(self.core.tick(time.time()))
        if self.bus.dropped > self._dropped:
            n, self._dropped = self.bus.dropped - self._dropped, self.bus.dropped
            self.bus.event("error", f"inbox full: {n} input sample(s) dropped ({self._dropped} since "
                           "start); goals, cancels or map updates among them got no answer, resend "
                           "them", level="error", dropped=self._dropped)
        plan = self.core.current_plan()
        if plan is not None and time.monotonic() - self._last_republish >= self.cfg.republish:
            self.bus.publish(keys.plan(self.v), plan, reliable=True)
            self._last_republish = time.monotonic()

    # ----------------------------------------------------------------- persistence
    def _persist(self) -> None:
        """Write the current goal to the state file when it changed (atomic replace)."""
        path = self.cfg.state_file
        if path is None:
            return
        a = self.core.active
        state: dict[str, object] = {"goal": a.goal.to_dict() if a else None}
        if state == self._persisted or self._pending_recovery is not None:
            return  # unchanged, or the file still holds a goal to re-adopt
        self._persisted = state
        tmp = path.with_suffix(path.suffix + ".tmp")
        try:
            tmp.write_text(json.dumps(state), encoding="utf-8")
            os.replace(tmp, path)
        except OSError as exc:
            self._warn_once("persist", f"cannot write state file {path}: {exc}")

    def _recover(self) -> None:
        """Re-adopt the goal persisted by a previous run, once a vehicle position is known."""
        path = self.cfg.state_file
        if path is None or not path.is_file():
            return
        try:
            state = json.loads(path.read_text(encoding="utf-8"))
            goal = Goal.from_dict(state["goal"]) if state.get("goal") else None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            self._warn_once("recover", f"ignoring unreadable state file {path}: {exc}")
            return
        self._pending_recovery = goal

    def try_recover(self) -> None:
        goal = self._pending_recovery
        if goal is None or self.core.nav is None or self.core.origin is None:
            return  # a georeferenced map also waits for the vehicle's EKF origin
        self._pending_recovery = None
        log.info("recovering goal %s from %s", goal.id, self.cfg.state_file)
        self._emit(self.core.handle_goal(goal, time.time()))
        self._persist()


def compile_elsewhere(space: SimpleNamespace | None, names: list[str], argv: list[str],
                      events: dict[str, threading.Event] | None = None) -> subprocess.Popen[str] | None:
    """Start ``argv``, a process that compiles the kernels ``names`` into numba's cache and prints
    ``compiled NAME ...`` after each; ``events`` (filled here when given) holds one event per name, set once
    it has (or the process has exited).  A first call in ``space`` (None: numba is not imported yet; see
    :func:`attach`) of one of them waits for its event, then loads it from the cache (or compiles it if the
    process did not).  None (nothing waits) if the process cannot be started."""
    events = {} if events is None else events
    events.update({n: threading.Event() for n in names})
    if space is not None:
        attach(space, events)
    try:
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, text=True)
    except OSError as exc:
        log.warning("cannot start %s (%s): compiling every kernel here", argv[:4], exc)
        for e in events.values():
            e.set()
        return None
    kernels.elsewhere.update(names)  # meanwhile a field searches in numpy and climbs plain

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            words = line.split()
            if len(words) > 1 and words[0] == "compiled" and words[1] in events:
                kernels.elsewhere.discard(words[1])
                events[words[1]].set()
        proc.wait()
        kernels.elsewhere.difference_update(names)
        for e in events.values():
            e.set()

    threading.Thread(target=read, name="kernels-elsewhere", daemon=True).start()
    return proc


def attach(space: SimpleNamespace, events: dict[str, threading.Event]) -> None:
    """The first call in ``space`` of each kernel of ``events`` waits for its event
    (:func:`compile_elsewhere`)."""
    for n, e in events.items():
        first = getattr(space, n)
        if hasattr(first, "elsewhere"):  # not called yet (a call puts numba's dispatcher in its place)
            first.elsewhere = e


#: the kernels a goal needs (its search and its climb): compiled first by the warm-up's ``compile`` process
GOAL_KERNELS = ("search", "climb")
#: the ``compile`` process's niceness: it takes the cores the planner leaves idle
COMPILE_NICE = 10


_looked = threading.Event()  # the warm-up has looked at numba's cache (kernels.elsewhere is filled)
#: [s] longest wait of a goal for that look (numba's import, then an index read per kernel)
LOOK_WAIT = 120.0


def start_warm_up(children: list[subprocess.Popen[str]]) -> threading.Thread:
    """:func:`warm_up` in a background thread; a goal's search or climb of the compiled form waits until
    it has looked at numba's cache (``kernels.verdict``), then runs without what is compiled elsewhere."""
    _looked.clear()
    kernels.verdict = lambda: _looked.wait(LOOK_WAIT)
    t = threading.Thread(target=warm_up, args=(children,), name="kernels-warm-up", daemon=True)
    t.start()
    return t


def warm_up(children: list[subprocess.Popen[str]]) -> None:
    """The compiled kernels at boot (a map above ``compile_above``): numba imported, every kernel loaded
    from numba's cache.  The kernels missing from it are compiled by a ``compile`` process (appended to
    ``children``; niceness :data:`COMPILE_NICE`), a goal's kernels first; until that process has compiled
    them a goal's distance search runs in numpy (services/planner/wave.py) and its climb plain, so the
    first goal of a fresh install is answered at once; a kernel of another goal waits for the process
    (docs/planner.md, "Cold start and memory").  Then every kernel is loaded here from the cache.

    A fresh install (no index file of the kernels in numba's cache, :func:`_jit.nothing_cached`) is told
    without importing numba: every kernel goes to the process at once, and numba is imported here only once
    it has compiled a goal's kernels, so its import (~0.3-0.7 s of the interpreter's lock) neither delays
    the first goal nor slows its numpy search."""
    from services.planner import _jit, _kernels

    events: dict[str, threading.Event] = {}
    space: SimpleNamespace | None = None
    child = None
    try:
        if _jit.nothing_cached(_kernels):
            missing = list(_jit.kernel_names(_kernels))
        else:
            space = kernels.compiled()
            missing = [n for n in space.__kernels__ if not _jit.cached(_jit.dispatcher(space, n))]
        rest = [n for n in GOAL_KERNELS if n in missing] + [n for n in missing if n not in GOAL_KERNELS]
        if rest:
            argv = [sys.executable, "-m", "services.planner", "compile", *rest, "--parent", str(os.getpid()),
                    "--nice", str(COMPILE_NICE)]
            child = compile_elsewhere(space, rest, argv, events)
            if child is not None:
                children.append(child)
                log.info("compiling the kernels %s in process %d", ", ".join(rest), child.pid)
    finally:
        kernels.verdict = None
        _looked.set()
    if child is not None:
        if space is None:
            for n in GOAL_KERNELS:
                if n in events:
                    events[n].wait(_jit.ELSEWHERE_WAIT)
            space = kernels.compiled()
            attach(space, {n: e for n, e in events.items() if not e.is_set()})
        for e in events.values():
            e.wait(_jit.ELSEWHERE_WAIT)
    kernels.warm_up()


def run(cfg: PlannerConfig, stop: object) -> int:
    children: list[subprocess.Popen[str]] = []
    if cfg.occupancy.size > cfg.settings.compile_above:
        # a large map: load the kernels from numba's cache (or have them compiled) while the rest boots; a
        # goal meanwhile searches in numpy (docs/planner.md, "Cold start and memory")
        start_warm_up(children)
    try:
        return _serve(cfg, stop)
    finally:
        for c in list(children):
            if c.poll() is None:
                c.terminate()
                try:
                    c.wait(5.0)
                except subprocess.TimeoutExpired:
                    c.kill()


def _serve(cfg: PlannerConfig, stop: object) -> int:
    with open_session(cfg.bus) as session:
        bus = Bus(session, cfg.vehicle, SERVICE, announce=False)
        svc = PlannerService(bus, cfg)
        bus.set_status(svc.status)
        svc.start()
        bus.announce()  # presence only once goals can be received
        log.info("planner up: map %s, cell %.3g m, vehicle %s, radius %.3g m + clearance %.3g m "
                 "(%d cells inflated)", cfg.occupancy.shape, cfg.settings.cell_size, cfg.vehicle,
                 cfg.settings.radius, cfg.settings.clearance,
                 int(np.count_nonzero(svc.core.occ)) - int(np.count_nonzero(svc.core.cspace.raw)))
        try:
            while not stop.is_set():  # type: ignore[attr-defined]
                item = bus.get(timeout=0.1)
                if item is not None:
                    svc.handle(item)
                    for more in bus.drain(256):
                        svc.handle(more)
                svc.try_recover()
                svc.tick()
        finally:
            bus.close()
    return 0


def main(cfg: PlannerConfig, stop: object) -> int:
    """Run the planner service until ``stop`` is set (options: :func:`parse_args`, called by
    ``services.planner.__main__``)."""
    return run(cfg, stop)
