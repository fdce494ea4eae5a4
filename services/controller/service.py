"""The controller service: MAVLink vehicle link + Zenoh, around :class:`ControllerCore`.

    python -m services.controller --mavlink URL [--max-speed M/S] [--no-compensation]
                                  [--rate HZ] [--ekf-origin LAT,LON[,ALT]] [zenoh options]

(options: :mod:`services.controller.__main__`). Threads:

* the service loop (the caller of :func:`main`) owns the bus and the core: per control tick
  (fixed rate, default 20 Hz) vehicle telemetry -> NavState on ``uuv/{v}/nav``; Plan
  (``uuv/{v}/plan``), CurrentEstimate (``uuv/{v}/current``) and the estimator's presence
  from the inbox -> ControllerCore -> SET_POSITION_TARGET_LOCAL_NED to the vehicle and the
  Setpoint on ``uuv/{v}/setpoint``; the vehicle's STATUSTEXTs -> ``autopilot`` events; its
  EKF origin -> ``uuv/{v}/origin``; status queries are answered here (protocol.bus). A new
  plan, and the worker's engagement outcome (a wake-up in the inbox), are acted on at once (one extra
  setpoint), not at the next tick; the planner's re-sent copy of
  the plan being flown (byte for byte) is not decoded again (docs/performance.md, "Starved CPU");
* VehicleLink's receive thread (services.controller.vehicle);
* one vehicle worker (:class:`VehicleWorker`) for everything that waits for the vehicle's
  answers: telemetry rates, EKF origin and failsafe parameters when a vehicle (re)appears,
  and GUIDED + arming when the loop asks. Its outcomes go back to the loop by a queue; it
  never touches the bus. It is joined at shutdown.
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol import keys
from protocol.bus import Bus, BusConfig, Inbound, open_session
from protocol.codec import decode
from protocol.errors import ProtocolError
from protocol.messages import Cancel, CurrentEstimate, Dvl, NavState, Notice, Origin, Plan, Resume, Status
from services.controller.autopilot import RETRY_FIRST, RefusalLog, TextFilter
from services.controller.core import ControllerCore, ControllerSettings, TickResult
from services.controller.vehicle import Engagement, VehicleLink

log = logging.getLogger("services.controller")
SERVICE = "controller"
ENGAGE_TIMEOUT = 5.0  # [s] one attempt at GUIDED + arming
ORIGIN_PERIOD = 5.0  # [s] Origin re-published (and a missing EKF origin asked for / set again)
FAILSAFE_PARAMS = ("FS_GCS_ENABLE", "FS_PILOT_INPUT", "MAV_GCS_SYSID", "SYSID_MYGCS", "EK3_SRC1_POSXY",
                   "EK3_SRC1_VELXY")
#: EK3_SRC*_POSXY / _VELXY value of external navigation (AP_NavEKF_Source: a DVL through VISO_TYPE MAVLink)
EKF_SOURCE_EXTNAV = 6
PARAM_ATTEMPTS = 3  # PARAM_REQUEST_READ / PARAM_SET rounds, one second apart
REASON_BEFORE = 3.0  # [s] an autopilot STATUSTEXT this long before an override explains it
REASON_WAIT = 0.5  # [s] an override event waits this long for the autopilot's STATUSTEXT
REASON_SEVERITY = 4  # MAV_SEVERITY_WARNING and worse: the texts that can explain an override
WAKE = "wake"  # the inbox tag of the worker's wake-up (no payload, nothing on the bus)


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
    ekf_origin: tuple[float, float, float] | None = None  # [deg, deg, m]: set if the vehicle has none
    tlog: Path | None = None  # keep every MAVLink packet sent and received in this .tlog file
    fs_pilot_input: int | None = None  # set ArduSub's FS_PILOT_INPUT to this (None: leave it)
    text_period: float = 10.0  # [s] between two events of the same STATUSTEXT
    telemetry_hz: float = 20.0
    frame: str = "local_ned"  # velocity setpoints in MAV_FRAME_LOCAL_NED or MAV_FRAME_BODY_FRD


@dataclass
class VehicleWorker:
    """The one thread that waits for the vehicle (see the module docstring)."""

    link: VehicleLink
    cfg: ControllerConfig
    results: queue.Queue[tuple[str, Any]] = field(default_factory=queue.Queue)
    _wanted: threading.Event = field(default_factory=threading.Event)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None
    busy: bool = False  # an engagement was asked for and its outcome is not back yet
    _params: _ParamReads | None = None
    _proceed: Any = None
    #: called (on the worker's thread) once an engagement's outcome is queued, so that the service
    #: loop acts on it at once instead of at its next tick
    wake: Any = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="vehicle-worker", daemon=True)
        self._thread.start()

    def request_engage(self, proceed: Any = None) -> None:
        """Engage the vehicle (GUIDED, then arming); ``proceed()`` is asked before each step,
        so an engagement the controller no longer wants (an override meanwhile) stops."""
        self._proceed = proceed
        self.busy = True
        self._wanted.set()

    def close(self, timeout: float = ENGAGE_TIMEOUT + 1.0) -> None:
        self._stop.set()
        self._wanted.set()
        if self._thread is not None:
            self._thread.join(timeout=timeout)
            if self._thread.is_alive():
                log.warning("vehicle worker did not stop within %.1f s", timeout)
            self._thread = None

    def _run(self) -> None:
        prepared = -1  # link epoch
        next_origin = 0.0
        while not self._stop.is_set():
            try:
                link = self.link
                if link.target_system is None or not link.link_ok():
                    self._stop.wait(0.1)
                    continue
                if link.epoch != prepared:
                    prepared = link.epoch
                    self._prepare()
                    self._params = _ParamReads(epoch=prepared)
                    next_origin = time.monotonic() + 2.0
                if self._wanted.is_set():  # an engagement comes first: nothing else blocks it
                    self._wanted.clear()
                    if self._stop.is_set():
                        break
                    outcome = link.engage(timeout=ENGAGE_TIMEOUT, proceed=self._proceed)
                    self.busy = False
                    self.results.put(("engagement", outcome))
                    if self.wake is not None:
                        self.wake()
                    continue
                self._step_params(time.monotonic())
                if (self.cfg.ekf_origin is not None and link.origin() is None
                        and time.monotonic() >= next_origin):
                    next_origin = time.monotonic() + ORIGIN_PERIOD
                    self._origin()
                self._wanted.wait(0.1)
            except Exception:  # the worker must not die: log, report, go on
                log.exception("vehicle worker")
                self.busy = False
                self.results.put(("error", "vehicle worker failed; see the controller's log"))
                self._stop.wait(1.0)

    def _prepare(self) -> None:
        refused = self.link.request_telemetry(time.monotonic() + 3.0)
        self.link.request_origin()
        self.results.put(("prepared", {"telemetry_refused": refused}))

    def _origin(self) -> None:
        """The vehicle still has no EKF origin: give it the configured one. (Without one
        configured nothing is asked again: ArduPilot sends GPS_GLOBAL_ORIGIN by itself when its
        EKF sets an origin, and the request when the vehicle appeared covers one set before.)"""
        assert self.cfg.ekf_origin is not None
        lat, lon, alt = self.cfg.ekf_origin
        self.link.set_origin(lat, lon, alt)
        self.results.put(("origin_set", self.cfg.ekf_origin))
        self.link.request_origin()

    def _step_params(self, now: float) -> None:
        """The failsafe parameters, without waiting: PARAM_REQUEST_READ (and PARAM_SET of
        FS_PILOT_INPUT when configured) re-sent every second, a few times; the receive thread
        collects the PARAM_VALUEs. A vehicle does not answer for a parameter it does not have
        (MAV_GCS_SYSID is SYSID_MYGCS in older firmware)."""
        pr, link = self._params, self.link
        if pr is None:
            return
        have = {n: v for n in FAILSAFE_PARAMS if (v := link.param(n)) is not None}
        complete = {"FS_GCS_ENABLE", "FS_PILOT_INPUT", "EK3_SRC1_POSXY", "EK3_SRC1_VELXY"} <= set(have) and (
            "MAV_GCS_SYSID" in have or "SYSID_MYGCS" in have)
        if not pr.reported:
            if complete or pr.reads >= PARAM_ATTEMPTS:
                pr.reported = True
                self.results.put(("params", have))
            elif now >= pr.next_read:
                pr.reads += 1
                pr.next_read = now + 1.0
                link.request_params([n for n in FAILSAFE_PARAMS if n not in have])
        want = self.cfg.fs_pilot_input
        if want is not None and not pr.set_reported and "FS_PILOT_INPUT" in have:
            if have["FS_PILOT_INPUT"] == float(want):
                pr.set_reported = True
                if pr.sets:
                    self.results.put(("fs_pilot_input", True))
            elif pr.sets >= PARAM_ATTEMPTS:
                pr.set_reported = True
                self.results.put(("fs_pilot_input", False))
            elif now >= pr.next_set:
                pr.sets += 1
                pr.next_set = now + 1.0
                link.send_param("FS_PILOT_INPUT", float(want))


@dataclass
class _ParamReads:
    epoch: int
    reads: int = 0
    next_read: float = 0.0
    reported: bool = False
    sets: int = 0
    next_set: float = 0.0
    set_reported: bool = False


class ControllerService:
    def __init__(self, bus: Bus, link: VehicleLink, cfg: ControllerConfig) -> None:
        self.bus, self.link, self.cfg = bus, link, cfg
        self.v = cfg.vehicle
        self.core = ControllerCore(cfg.settings, started=time.time())
        self._overrides: list[tuple[float, float, Notice]] = []  # (seen [s], publish by [s], notice)
        self.worker: VehicleWorker | None = None
        self.texts = TextFilter(period=cfg.text_period)
        self.refusals = RefusalLog()
        self.sent = 0
        self.errors = 0
        self._engage_after = 0.0
        self._last_nav_stamp = -1.0
        self._origin: tuple[float, float, float] | None = None
        self._origin_next = 0.0
        self._gcs_warned = False
        self._followed: tuple[bytes, Plan] | None = None  # the payload of the plan being flown, and it

    def status(self) -> Status:
        """Runs on the service loop's thread (the bus answers queries there)."""
        c = self.core
        return Status(stamp=time.time(), service=SERVICE,
                      state="following" if c.follower else ("holding" if c.hold else "idle"),
                      uptime_s=self.bus.uptime(),
                      details={"goal_id": c.plan.goal_id if c.plan else None,
                               "authority": c.authority.value, "authority_goal": c.authority_goal,
                               "on_override": self.cfg.settings.on_override,
                               "plan_seq": c.plan.seq if c.plan else None,
                               "setpoints_sent": self.sent, "link": c.link_state.value,
                               "current": c.current_state.value, "errors": self.errors,
                               "nav_quality": {**c.nav.details(), "external_nav": c.external_nav,
                                               "dvl_timeout": c.s.dvl_timeout},
                               "compensation": self.cfg.settings.compensation,
                               "setpoint": self.cfg.settings.setpoint_kind,
                               "preflight": self.link.preflight() if self.link else None,
                               "engage": self.refusals.last,
                               "autopilot_texts": {"passed": self.texts.passed, "held": self.texts.held},
                               "mavlink": self.link.stats() if self.link else None})

    def start(self) -> None:
        self.bus.subscribe(keys.plan(self.v), "plan")
        self.bus.subscribe(keys.current(self.v), "current")
        self.bus.subscribe(keys.resume(self.v), "resume")
        self.bus.subscribe(keys.dvl(self.v), "dvl")
        self.bus.subscribe_liveliness(keys.alive(self.v, "estimator"), "alive")
        self.worker = VehicleWorker(self.link, self.cfg, wake=self._wake)
        self.worker.start()

    def _wake(self) -> None:
        """(The worker's thread) an engagement's outcome is queued: the loop steps at once, so the
        first setpoint of a goal that engaged the vehicle leaves as soon as it is GUIDED and armed."""
        try:
            self.bus.inbox.put_nowait(Inbound(WAKE, b"", "", time.time()))
        except (queue.Full, AttributeError):  # a full inbox steps soon anyway
            pass

    def close(self) -> None:
        self._flush_overrides(force=True)
        if self.worker is not None:
            self.worker.close()
            self.worker = None

    def handle(self, item: Inbound) -> bool:
        """Handle one inbound sample; True when the loop should step at once: a new plan was
        adopted, or the worker has an engagement's outcome (:meth:`_wake`)."""
        now = time.time()
        if item.tag == WAKE:
            return True
        try:
            if item.tag == "plan":
                if self._followed is not None and self._followed[1] is self.core.plan \
                        and item.payload == self._followed[0]:
                    return False  # the planner's re-sent copy of the plan being flown: not decoded again
                plan = decode(Plan, item.payload)
                if self.core.on_plan(plan, now):
                    self._followed = (item.payload, plan)
                    log.info("following plan %s/%d (%d waypoints, %.2f m)", plan.goal_id, plan.seq,
                             len(plan.waypoints), plan.length)
                    return True
            elif item.tag == "current":
                self.core.on_current(decode(CurrentEstimate, item.payload), now)
            elif item.tag == "dvl":
                self.core.on_dvl(decode(Dvl, item.payload), now)
            elif item.tag == "alive":
                self.core.on_estimator_presence(bool(item.payload))
            elif item.tag == "resume":
                self._resume(item.payload, now)
        except ProtocolError as exc:
            self.errors += 1
            log.warning("ignoring malformed %s: %s", item.tag, exc)
        except Exception:  # never die from a message
            self.errors += 1
            log.exception("while handling %s", item.tag)
        return False

    def _resume(self, payload: bytes, now: float) -> None:
        try:
            msg = decode(Resume, payload, now=now)
        except ProtocolError as exc:
            self.bus.event("warning", f"resume ignored: {exc}", level="warning", field=exc.field)
            return
        notes = self.core.on_resume(msg.goal_id, msg.reason, now)
        for n in notes:
            self._note(n)
        if any(n.kind == "resumed" for n in notes):
            log.info("resumed by an operator: engaging the vehicle")
            self._engage_after = 0.0

    def step(self) -> None:
        now = time.time()
        self._vehicle_news(now)
        st = self.link.state()
        link_ok = self.link.link_ok()
        if st.have_position and st.stamp != self._last_nav_stamp:
            self._last_nav_stamp = st.stamp
            # what the vehicle is obeying: the last setpoint while engaged, else nothing
            cmd = self.core.last_command if (st.armed and st.mode == "GUIDED") else (0.0, 0.0, 0.0)
            self.bus.publish(keys.nav(self.v), NavState(
                stamp=st.stamp, position=st.position, velocity=st.velocity, attitude=st.attitude,
                depth=st.depth, armed=st.armed, mode=st.mode, commanded=cmd, link_ok=link_ok,
                motor_pwm=st.motor_pwm, dvl_water_velocity=st.dvl_water_velocity))
        # no position yet (e.g. a restarted controller, the vehicle still GUIDED): st.position is
        # a placeholder (0, 0, 0), which must not be followed or taken as arrival at (0, 0)
        engaged = st.armed and st.mode == "GUIDED"
        ekf = None if st.ekf is None else (st.ekf.flags, st.ekf.pos_horiz_variance)
        res: TickResult = self.core.tick(now, st.position, link_ok, engaged, mode=st.mode, armed=st.armed,
                                         have_position=st.have_position, ekf=ekf,
                                         position_age=st.position_age)
        for n in res.notes:
            if n.kind == "override":  # sent once the autopilot's reason had a moment to arrive
                self._overrides.append((time.monotonic(), time.monotonic() + REASON_WAIT, n))
            else:
                self._note(n)
        self._flush_overrides()
        if res.cancel is not None:
            self._cancel(res.cancel)
        if res.command is not None:
            try:
                self.link.send_velocity(res.command, heading=res.heading, frame=self.cfg.frame,
                                        position=res.position)
                self.sent += 1
            except (ValueError, OSError) as exc:
                self.errors += 1
                log.warning("setpoint not sent: %s", exc)
                return
            if res.setpoint is not None:
                self.bus.publish(keys.setpoint(self.v), res.setpoint)
        w = self.worker
        if (res.want_engaged and link_ok and not engaged and now >= self._engage_after
                and w is not None and not w.busy):
            self._engage_after = now + RETRY_FIRST
            w.request_engage(proceed=lambda: self.core.want_engaged)

    def _flush_overrides(self, force: bool = False) -> None:
        """Publish the override events whose autopilot reason came or whose wait is over: the
        latest STATUSTEXT from REASON_BEFORE before the override to now is its reason."""
        mono = time.monotonic()
        keep: list[tuple[float, float, Notice]] = []
        for seen, by, n in self._overrides:
            texts = [(t, sev, txt) for t, sev, txt in self.link.recent_texts()
                     if t >= seen - REASON_BEFORE and sev <= REASON_SEVERITY]
            if not (texts and max(t for t, _s, _x in texts) >= seen) and mono < by and not force:
                keep.append((seen, by, n))  # nothing since the override yet: wait a little
                continue
            reason = texts[-1][2] if texts else None
            self.bus.event(n.kind, n.message + (f" (autopilot: {reason})" if reason else ""),
                           level=n.level, goal_id=n.goal_id, **{**n.data, "reason": reason})
            log.warning("override: %s%s", n.message, f" (autopilot: {reason})" if reason else "")
        self._overrides = keep

    def _cancel(self, goal_id: str) -> None:
        """``on_override = "abort"``: the goal is given up; the planner ends it (goal_cancelled)."""
        try:
            self.bus.publish(keys.cancel(self.v), Cancel(stamp=time.time(), goal_id=goal_id,
                                                         reason="the vehicle was taken over (override)"),
                             reliable=True)
        except ProtocolError as exc:
            self.errors += 1
            log.warning("cancel not sent: %s", exc)

    # ----------------------------------------------------------------- the vehicle's news
    def _vehicle_news(self, now: float) -> None:
        """Outcomes of the worker, the autopilot's texts and its EKF origin -> events / Origin."""
        mono = time.monotonic()
        texts = self.link.take_texts()
        for _t, severity, text in texts:
            n = self.texts.offer(severity, text, mono)
            if n is not None:
                self._note(n)
        w = self.worker
        while w is not None:
            try:
                what, value = w.results.get_nowait()
            except queue.Empty:
                break
            self._outcome(what, value, now, mono)
        origin = self.link.origin()
        if origin is not None and (origin != self._origin or now >= self._origin_next):
            if origin != self._origin:
                self.bus.event("autopilot", f"vehicle EKF origin {origin[0]:.7f}, {origin[1]:.7f}, "
                               f"{origin[2]:.1f} m", latitude=origin[0], longitude=origin[1],
                               altitude=origin[2])
            self._origin, self._origin_next = origin, now + ORIGIN_PERIOD
            try:
                self.bus.publish(keys.origin(self.v), Origin(stamp=now, latitude=origin[0],
                                                             longitude=origin[1], altitude=origin[2]),
                                 reliable=True)
            except ProtocolError as exc:
                self.errors += 1
                log.warning("vehicle origin not published: %s", exc)

    def _outcome(self, what: str, value: Any, now: float, mono: float) -> None:
        if what == "engagement":
            e: Engagement = value
            if e.result == "withdrawn":  # an override (or a cancel) came while it was under way
                log.info("engagement withdrawn before %s", e.step)
                return
            if e.ok:
                self.refusals.engaged()
                self.bus.event("engaged", "vehicle in GUIDED and armed")
                return
            delay, notice = self.refusals.refused(e.step, e.result, e.reason, now)
            self._engage_after = now + delay
            if notice is not None:
                self._note(notice)
            if e.reason:
                sev = next((s for _t, s, t in reversed(self.link.recent_texts()) if t == e.reason), 4)
                again = self.texts.explain(sev, e.reason, mono)
                if again is not None:
                    self._note(again)
        elif what == "params":
            gcs = value.get("MAV_GCS_SYSID", value.get("SYSID_MYGCS"))
            log.info("vehicle failsafe parameters: %s", value)
            src = [value.get(n) for n in ("EK3_SRC1_POSXY", "EK3_SRC1_VELXY")]
            if any(x is not None for x in src):
                self.core.external_nav = EKF_SOURCE_EXTNAV in [None if x is None else int(x) for x in src]
                if self.core.external_nav:
                    log.info("the autopilot navigates on external navigation (EK3_SRC1_POSXY/VELXY %s): "
                             "no valid DVL bottom track for %g s holds the vehicle", src,
                             self.cfg.settings.dvl_timeout)
            if gcs is not None and int(gcs) == self.cfg.source_system and not self._gcs_warned:
                self._gcs_warned = True
                self.bus.event("warning", f"the controller uses system id {self.cfg.source_system}, the "
                               "vehicle's ground station id: its HEARTBEAT keeps ArduSub's GCS failsafe "
                               "from seeing the ground station go; use another --source-system",
                               level="warning", gcs_sysid=int(gcs))
        elif what == "fs_pilot_input":
            self.bus.event("autopilot" if value else "warning",
                           f"FS_PILOT_INPUT {'set to' if value else 'could not be set to'} "
                           f"{self.cfg.fs_pilot_input}", level="info" if value else "warning")
        elif what == "origin_set":
            lat, lon, alt = value
            log.info("vehicle has no EKF origin: sent SET_GPS_GLOBAL_ORIGIN %.7f, %.7f, %.1f m",
                     lat, lon, alt)
        elif what == "error":
            self.errors += 1
            self.bus.event("error", str(value), level="error")

    def _note(self, n: Notice) -> None:
        self.bus.event(n.kind, n.message, level=n.level, goal_id=n.goal_id, **n.data)


def main(cfg: ControllerConfig, stop: threading.Event) -> int:
    """Run the controller until ``stop`` is set; 0 on a clean shutdown."""
    link = VehicleLink(cfg.mavlink, source_system=cfg.source_system,
                       source_component=cfg.source_component, signing_key=cfg.signing_key,
                       telemetry_hz=cfg.telemetry_hz, link_timeout=cfg.settings.link_timeout,
                       tlog=cfg.tlog)
    link.start()
    svc: ControllerService | None = None
    try:
        with open_session(cfg.bus) as session:
            bus = Bus(session, cfg.vehicle, SERVICE)
            svc = ControllerService(bus, link, cfg)
            bus.set_status(svc.status)
            svc.start()
            period = 1.0 / cfg.rate
            next_tick = time.monotonic()
            try:
                while not stop.is_set():
                    item = bus.get(timeout=next_tick - time.monotonic())
                    if item is not None and svc.handle(item):
                        svc.step()  # act on a new plan (or the vehicle just engaged) at once
                    if time.monotonic() >= next_tick:
                        svc.step()
                        next_tick += period  # a fixed schedule: no drift
                        late = time.monotonic() - next_tick
                        if late > period:  # overran ticks: the overdue one at once, the rest dropped
                            next_tick += period * math.floor(late / period)
            finally:
                link.close()  # ends the worker's waits at once
                svc.close()
                bus.close()
    finally:
        link.close()
    return 0
