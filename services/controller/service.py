"""The controller service: MAVLink vehicle link + Zenoh, around :class:`ControllerCore`.

    python -m services.controller --mavlink URL [--speed M/S] [--max-speed M/S]
                                  [--no-compensation] [--rate HZ] [zenoh options]

Data flow per control tick (fixed rate, default 20 Hz): vehicle telemetry (VehicleLink's
receive thread) -> NavState on ``uuv/{v}/nav``; Plan (``uuv/{v}/plan``) and CurrentEstimate
(``uuv/{v}/current``) from the inbox -> ControllerCore -> SET_POSITION_TARGET_LOCAL_NED to
the vehicle and the Setpoint with its parts on ``uuv/{v}/setpoint``. A new plan is acted on
at once (one extra setpoint), not at the next tick.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import zenoh

from protocol import keys
from protocol.bus import (
    Bus,
    BusConfig,
    Inbound,
    add_bus_arguments,
    bus_config_from_args,
    configure_logging,
    open_session,
    stop_on_signals,
)
from protocol.codec import decode
from protocol.errors import ProtocolError
from protocol.mavlink import load_signing_key
from protocol.messages import CurrentEstimate, NavState, Notice, Plan, Status
from services.controller.core import ControllerCore, ControllerSettings, TickResult
from services.controller.vehicle import VehicleLink

log = logging.getLogger("services.controller")
SERVICE = "controller"


@dataclass(frozen=True, slots=True, kw_only=True)
class ControllerConfig:
    bus: BusConfig
    vehicle: str
    mavlink: str
    source_system: int
    source_component: int
    signing_key: bytes | None
    rate: float  # [Hz]
    settings: ControllerSettings


def parse_args(argv: list[str]) -> ControllerConfig:
    p = argparse.ArgumentParser(prog="python -m services.controller",
                                description="current-compensating path follower, MAVLink to the vehicle")
    p.add_argument("--mavlink", default="udpin:127.0.0.1:14550", help="pymavlink connection string")
    p.add_argument("--source-system", type=int, default=255)
    p.add_argument("--source-component", type=int, default=191)
    p.add_argument("--signing-key", type=Path, default=None, help="MAVLink 2 signing key file (32 bytes)")
    p.add_argument("--rate", type=float, default=20.0, help="setpoint rate [Hz] (>= 20)")
    p.add_argument("--speed", type=float, default=1.0, help="unused unless a plan lacks one [m/s]")
    p.add_argument("--max-speed", type=float, default=2.0, help="top speed through the water [m/s]")
    p.add_argument("--no-compensation", action="store_true",
                   help="send v_d as is (the paper's BNNP baseline)")
    p.add_argument("--tolerance", type=float, default=0.25, help="arrival radius [m]")
    p.add_argument("--current-stale", type=float, default=2.0, help="[s]")
    p.add_argument("--current-hold", type=float, default=10.0, help="[s]")
    p.add_argument("--log-level", default="INFO")
    add_bus_arguments(p)
    ns = p.parse_args(argv)
    configure_logging(SERVICE, ns.log_level)
    if not 1.0 <= ns.rate <= 200.0:
        p.error("--rate must be within [1, 200] Hz")
    try:
        key = load_signing_key(ns.signing_key) if ns.signing_key else None
    except (OSError, ValueError) as exc:
        p.error(str(exc))
    return ControllerConfig(
        bus=bus_config_from_args(ns), vehicle=keys.check_vehicle(ns.vehicle), mavlink=ns.mavlink,
        source_system=ns.source_system, source_component=ns.source_component, signing_key=key,
        rate=ns.rate,
        settings=ControllerSettings(compensation=not ns.no_compensation, max_speed=ns.max_speed,
                                    tolerance=ns.tolerance, current_stale=ns.current_stale,
                                    current_hold=ns.current_hold),
    )


class ControllerService:
    def __init__(self, bus: Bus, link: VehicleLink, cfg: ControllerConfig) -> None:
        self.bus, self.link, self.cfg = bus, link, cfg
        self.v = cfg.vehicle
        self.core = ControllerCore(cfg.settings)
        self.sent = 0
        self.errors = 0
        self._engage_after = 0.0
        self._last_nav_stamp = -1.0

    def status(self) -> Status:
        c = self.core
        return Status(stamp=time.time(), service=SERVICE,
                      state="following" if c.follower else ("holding" if c.hold else "idle"),
                      uptime_s=self.bus.uptime(),
                      details={"goal_id": c.plan.goal_id if c.plan else None,
                               "plan_seq": c.plan.seq if c.plan else None,
                               "setpoints_sent": self.sent, "link": c.link_state,
                               "current": c.current_state, "errors": self.errors,
                               "compensation": self.cfg.settings.compensation,
                               "mavlink": self.link.stats()})

    def start(self, session: zenoh.Session) -> None:
        self.bus.subscribe(keys.plan(self.v), "plan")
        self.bus.subscribe(keys.current(self.v), "current")

        def on_alive(sample: zenoh.Sample) -> None:
            flag = b"1" if sample.kind == zenoh.SampleKind.PUT else b""
            with contextlib.suppress(queue.Full):
                self.bus.inbox.put_nowait(Inbound("alive", flag, str(sample.key_expr), time.time()))

        self._alive_sub = session.liveliness().declare_subscriber(
            keys.alive(self.v, "estimator"), on_alive, history=True)

    def handle(self, item: Inbound) -> bool:
        """Handle one inbound sample; True when a new plan was adopted."""
        now = time.time()
        try:
            if item.tag == "plan":
                plan = decode(Plan, item.payload)
                if self.core.on_plan(plan, now):
                    log.info("following plan %s/%d (%d waypoints, %.2f m)", plan.goal_id, plan.seq,
                             len(plan.waypoints), plan.length)
                    return True
            elif item.tag == "current":
                self.core.on_current(decode(CurrentEstimate, item.payload), now)
            elif item.tag == "alive":
                self.core.on_estimator_presence(bool(item.payload))
        except ProtocolError as exc:
            self.errors += 1
            log.warning("ignoring malformed %s: %s", item.tag, exc)
        except Exception:  # never die from a message
            self.errors += 1
            log.exception("while handling %s", item.tag)
        return False

    def step(self) -> None:
        now = time.time()
        st = self.link.state()
        link_ok = self.link.link_ok()
        if st.have_position and st.stamp != self._last_nav_stamp:
            self._last_nav_stamp = st.stamp
            # what the vehicle is obeying: the last setpoint while engaged, else nothing
            cmd = self.core.last_command if (st.armed and st.mode == "GUIDED") else (0.0, 0.0, 0.0)
            self.bus.publish(keys.nav(self.v), NavState(
                stamp=st.stamp, position=st.position, velocity=st.velocity, attitude=st.attitude,
                depth=st.depth, armed=st.armed, mode=st.mode, commanded=cmd, link_ok=link_ok))
        # no position yet (e.g. a restarted controller, the vehicle still GUIDED): st.position is
        # a placeholder (0, 0, 0), which must not be followed or taken as arrival at (0, 0)
        engaged = st.armed and st.mode == "GUIDED" and st.have_position
        res: TickResult = self.core.tick(now, st.position, link_ok, engaged)
        for n in res.notes:
            self._note(n)
        if res.command is not None:
            try:
                self.link.send_velocity(res.command)
                self.sent += 1
            except (ValueError, OSError) as exc:
                self.errors += 1
                log.warning("setpoint not sent: %s", exc)
                return
            if res.setpoint is not None:
                self.bus.publish(keys.setpoint(self.v), res.setpoint)
        if res.want_engaged and link_ok and not engaged and now >= self._engage_after:
            self._engage_after = now + 2.0
            threading.Thread(target=self._engage, name="engage", daemon=True).start()

    def _engage(self) -> None:
        ok = self.link.engage(timeout=5.0)
        if ok:
            self.bus.event("engaged", "vehicle in GUIDED and armed")
        else:
            self.bus.event("warning", "could not set GUIDED / arm the vehicle; retrying", level="warning")

    def _note(self, n: Notice) -> None:
        self.bus.event(n.kind, n.message, level=n.level, goal_id=n.goal_id, **n.data)


def run(cfg: ControllerConfig, stop: threading.Event) -> int:
    link = VehicleLink(cfg.mavlink, source_system=cfg.source_system,
                       source_component=cfg.source_component, signing_key=cfg.signing_key)
    link.start()
    try:
        with open_session(cfg.bus) as session:
            bus = Bus(session, cfg.vehicle, SERVICE)
            svc = ControllerService(bus, link, cfg)
            bus.set_status(svc.status)
            svc.start(session)
            period = 1.0 / cfg.rate
            next_tick = time.monotonic()
            try:
                while not stop.is_set():
                    item = bus.get(timeout=next_tick - time.monotonic())
                    if item is not None and svc.handle(item):
                        svc.step()  # act on a new plan at once
                    if time.monotonic() >= next_tick:
                        svc.step()
                        next_tick += period
                        if time.monotonic() - next_tick > period:  # fell behind: resync
                            next_tick = time.monotonic() + period
            finally:
                svc._alive_sub.undeclare()
                bus.close()
    finally:
        link.close()
    return 0


def main(argv: list[str]) -> int:
    cfg = parse_args(argv)
    stop = stop_on_signals()
    return run(cfg, stop)
