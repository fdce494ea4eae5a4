"""The estimator service: NavState in, :class:`CurrentFilter`, CurrentEstimate out.

    python -m services.estimator [--rate HZ] [--tau S] [--q Q] [--r R] [--max-speed M/S]
                                 [--stale S] [--semantics water_relative|over_ground]
                                 [--model FILE] [--dvl-sigma M/S] [--thrust-sigma M/S]
                                 [--mass KG] [zenoh options]
    python -m services.estimator calibrate ...   (services.estimator.calibrate)

Data flow: ``uuv/{v}/nav`` samples land in the Bus inbox; the loop decodes each one
(``protocol.codec``), keeps the components of the map's dimension (``--ndim``, which the launcher
sets from the scenario; a Plan on ``uuv/{v}/plan`` of another dimension overrides it: a 2D map's
vehicle has no vertical current, whatever its 3D navigation says), and
:class:`services.estimator.sources.SourceSelector` picks its through-water
velocity (a DVL water track: the DVL client's ``Dvl`` on ``uuv/{v}/dvl`` in water-track mode,
rotated into NED by the NavState's attitude, or the documented alternative, NavState's
``dvl_water_velocity`` from a DEBUG_VECT ``DVL_WATER``; the thrust model on the motor PWMs; or for
a water-relative vehicle the command; status ``water_velocity_from`` says which) and the
filter fuses the over-ground velocity against it; while a water track is fresh its samples refine the
thrust model's drag (:mod:`services.estimator.drag_fit`, status ``drag_fit``, ``--no-drag-fit``),
which the thrust model then uses on the axes where the fit is in use. The estimate says which
source it used and carries its covariance. At a fixed rate against
``time.monotonic`` it publishes the estimate on ``uuv/{v}/current``; with no accepted sample for
more than ``--stale`` seconds the estimate is published with ``valid=False`` and its sigma keeps
growing (the filter's random walk). A bad message never stops the service: decode errors are
counted and reported as a rate-limited ``warning`` event. Status on ``uuv/{v}/status/estimator``.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from protocol import keys
from protocol.bus import Bus, BusConfig, Inbound, open_session
from protocol.codec import M, decode
from protocol.errors import ProtocolError
from protocol.messages import (
    DEFAULT_VELOCITY_SEMANTICS,
    CurrentEstimate,
    Dvl,
    EstimateSource,
    NavState,
    Plan,
    Status,
    VelocitySemantics,
)
from services.estimator import sources as src
from services.estimator import thrust_model as tm
from services.estimator.drag_fit import IN_USE, DragFit, DragFitConfig
from services.estimator.filter import CurrentFilter, FilterInputError, Outcome

log = logging.getLogger("services.estimator")
SERVICE = "estimator"
WARN_EVERY = 10.0  # [s] at most one warning event per kind this often
MAX_BATCH = 256  # samples handled between two publication checks


@dataclass(frozen=True, slots=True, kw_only=True)
class EstimatorConfig:
    bus: BusConfig
    vehicle: str
    rate: float = 5.0  # [Hz] publication rate
    tau: float = 0.5  # [s] vehicle velocity time constant
    q: float = 1e-3  # [m^2/s^3] process noise density
    r: float = 0.01  # [m^2/s^2] measurement noise variance
    max_speed: float = 2.0  # [m/s] vehicle top speed through the water
    sigma0: float = 1.0  # [m/s] prior 1-sigma of the current
    stale: float = 2.0  # [s] without accepted samples -> valid=False
    ndim: int = 2  # the map's dimension, 2 | 3, until a Plan says otherwise
    semantics: VelocitySemantics = DEFAULT_VELOCITY_SEMANTICS  # what the vehicle's setpoint is
    model: str = str(tm.DEFAULT_MODEL)  # thrust model file (services.estimator.thrust_model)
    drag_fit: bool = True  # refine the thrust model's drag from a DVL water track (drag_fit.py)
    dvl_sigma: float = 0.02  # [m/s] DVL water-track noise, 1-sigma per axis
    thrust_sigma: float = 0.02  # [m/s] steady thrust model, 1-sigma per axis
    mass: float = 10.5  # [kg] acceleration correction of the thrust model (0: off)
    # the thrust model's systematic error, added to the reported sigma (docs/currents.md): its force
    # balance trusted to this fraction (1-sigma; 0: off) and this force [N] (None: the model's
    # calibration residual, 0.94 N for the shipped one), each thruster to thruster_rel_sigma
    force_rel_sigma: float = 0.2
    force_sigma: float | None = None
    thruster_rel_sigma: float = 0.05


class EstimatorService:
    """The adapter: one Bus, one CurrentFilter (created on the first NavState, in the map's
    dimension :attr:`ndim`)."""

    def __init__(self, bus: Bus, cfg: EstimatorConfig, model: tm.VehicleModel | None = None) -> None:
        self.bus = bus
        self.cfg = cfg
        self.model = model or tm.VehicleModel()
        self.selector = src.SourceSelector(src.SourceConfig(
            semantics=cfg.semantics, model=self.model, dvl_sigma=cfg.dvl_sigma,
            thrust_sigma=cfg.thrust_sigma, mass=cfg.mass, force_rel_sigma=cfg.force_rel_sigma,
            force_sigma=self.model.fit_rms if cfg.force_sigma is None else cfg.force_sigma,
            thruster_rel_sigma=cfg.thruster_rel_sigma))
        if cfg.drag_fit:  # the drag refined from the water track, fed and used by the selector
            self.selector.fit = DragFit(DragFitConfig(model_k=self.model.drag))
        self._fit_in_use = [False, False, False]  # per body axis, to log a change
        self.source = EstimateSource.NONE  # of the last fused measurement
        #: [m^2/s^2] the thrust model's systematic error at the last fused sample (sources.py), added
        #: to the reported covariance; None when the last fused sample was not the thrust model's
        self.systematic: np.ndarray | None = None
        self.sources = {s.value: 0 for s in EstimateSource}
        self.filter: CurrentFilter | None = None
        self.ndim = cfg.ndim  # the map's dimension: the estimate's
        self.last_nav: float | None = None  # [s] UNIX time of the last NavState received
        self.bad = 0  # malformed or unusable NavState messages
        self.outcomes = {o.value: 0 for o in Outcome}
        self.water_track = src.WaterTrack()  # the DVL client's (uuv/{v}/dvl)
        #: where each NavState's through-water velocity came from, finer than ``sources``
        self.water_from: dict[str, int] = {}
        self.water_last = "none"
        self._warned_at: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def status(self) -> Status:
        f, now = self.filter, time.time()
        est = f.estimate(now) if f else None
        return Status(stamp=now, service=SERVICE, state="estimating" if f and f.samples else "waiting",
                      uptime_s=self.bus.uptime(),
                      details={"samples": f.samples if f else 0,
                               "rejected": f.rejected if f else 0, "resets": f.resets if f else 0,
                               "last_nav_age_s": None if self.last_nav is None else now - self.last_nav,
                               "estimate_age_s": None if f is None or f.last_accepted is None
                               else f.age(now),
                               "velocity": list(est.velocity) if est else None,
                               "sigma": list(est.sigma) if est else None,
                               "bad_messages": self.bad, "dropped": self.bus.dropped,
                               "outcomes": dict(self.outcomes), "source": self.source,
                               "sources": dict(self.sources), "semantics": self.cfg.semantics,
                               "ndim": self.ndim, "water_velocity_from": self.water_last,
                               "water_velocity_sources": dict(self.water_from),
                               "dvl_water_track": {"reports": self.water_track.reports,
                                                   "invalid": self.water_track.invalid,
                                                   "age_s": self.water_track.age(now)},
                               "drag_fit": self.drag_fit_status(),
                               "model": self.model.name})

    def drag_fit_status(self) -> dict[str, object]:
        """Status ``drag_fit``: per body axis (forward, right, down) ``state`` (off, learning,
        in_use), ``k``, ``model_k``, ``samples``, ``rel_se``, ``bias``; ``refused`` samples and the
        ``last_refusal`` (docs/ICD.md, docs/currents.md)."""
        sel = self.selector
        fit = sel.fit if sel.fit is not None else DragFit(DragFitConfig(model_k=self.model.drag))
        d = fit.status(enabled=sel.fit is not None)
        d.update(refused=sel.fit_refused, last_refusal=sel.fit_error)
        return d

    # ----------------------------------------------------------------- input
    def handle(self, item: Inbound) -> None:
        if item.tag == "plan":
            self.on_plan(item)
            return
        if item.tag == "dvl":
            self.on_dvl(item)
            return
        nav = self._decode(NavState, item, "bad-nav")
        if nav is None:
            return
        self.last_nav = item.received
        n = self.ndim
        if len(nav.velocity) < n:
            self.bad += 1
            self._warn("bad-input", f"ignoring a {len(nav.velocity)}D NavState: the map is {n}D")
            return
        if self.filter is None:
            c = self.cfg
            self.filter = CurrentFilter(n, c.q, c.r, c.tau, c.max_speed, sigma0=c.sigma0,
                                        command_since_previous=True)
            self.selector.reset()

        def cut(v: tuple[float, ...] | None) -> tuple[float, ...] | None:
            return None if v is None else v[:n]  # NED: the first n are the map's axes

        dvl_water = cut(nav.dvl_water_velocity)  # DEBUG_VECT DVL_WATER, the documented alternative
        tcp_water = None if dvl_water is not None else self.water_track.ned(nav.stamp, nav.attitude, n)
        try:
            m = self.selector.select(nav.stamp, nav.velocity[:n], attitude=nav.attitude,
                                     motor_pwm=nav.motor_pwm,
                                     dvl_water_velocity=dvl_water if dvl_water is not None else tcp_water,
                                     water_velocity=cut(nav.water_velocity), commanded=cut(nav.commanded),
                                     armed=nav.armed)
            out = self.filter.update(nav.stamp, nav.velocity[:n], m.velocity, m.commanded,
                                     water_cov=m.covariance)
        except (FilterInputError, src.SourceError) as exc:  # NavState validation makes this unlikely
            self.bad += 1
            self._warn("bad-input", f"ignoring an unusable NavState: {exc}")
            return
        self.sources[m.source] += 1
        if self.selector.fit is not None and m.source == EstimateSource.DVL:
            self._log_fit()
        self.water_last = _water_from(m.source, dvl_water, tcp_water)
        self.water_from[self.water_last] = self.water_from.get(self.water_last, 0) + 1
        self.outcomes[out.value] += 1
        if out in (Outcome.ACCEPTED, Outcome.RESET):
            self.source = m.source
            self.systematic = m.systematic
        if out is Outcome.RESET:
            self._warn("reset", f"current estimate reset after {self.filter.max_rejections} "
                                "rejected samples in a row (the current changed or navigation jumped)")

    def _log_fit(self) -> None:
        """Log an axis of the drag fit coming into use or leaving it."""
        assert self.selector.fit is not None
        for j, a in enumerate(self.selector.fit.axes()):
            now = a.state == IN_USE
            if now != self._fit_in_use[j]:
                self._fit_in_use[j] = now
                log.info("drag fit %s on the %s axis: k %.2f N/(m/s)^2 (model %.2f), %d samples, "
                         "rel. s.e. %.4f", "in use" if now else "no longer in use",
                         ("forward", "right", "down")[j], a.k, a.model_k, a.samples, a.rel_se or 0.0)

    def on_dvl(self, item: Inbound) -> None:
        """A Dvl report: its water track (water-track mode) is kept for the NavStates to come."""
        d = self._decode(Dvl, item, "bad-dvl")
        if d is None:
            return
        if d.tracking == "water":
            self.water_track.update(d.stamp, d.water_velocity if d.valid else None)

    def on_plan(self, item: Inbound) -> None:
        """A Plan's waypoints have the map's dimension: estimate the current in it (the
        estimator restarts when it differs from ``--ndim``)."""
        try:
            plan = decode(Plan, item.payload)
        except ProtocolError:
            return  # the planner's business; the controller reports bad plans
        n = len(plan.waypoints[0])
        if n != self.ndim:
            self._warn("ndim", f"the map is {n}D (plan of goal {plan.goal_id}), not {self.ndim}D: "
                               f"estimating the {n}D current from now on (give --ndim {n})")
            self.ndim, self.filter, self.source, self.systematic = n, None, EstimateSource.NONE, None

    # ----------------------------------------------------------------- output
    def estimate(self, now: float) -> CurrentEstimate:
        f = self.filter
        if f is None:
            n = self.ndim
            return CurrentEstimate(stamp=now, velocity=(0.0,) * n, sigma=(self.cfg.sigma0,) * n,
                                   samples=0, valid=False, source=EstimateSource.NONE)
        est = f.estimate(now)
        valid = f.samples > 0 and f.age(now) <= self.cfg.stale
        cov = f.covariance(now)
        sigma, model_sigma = est.sigma, None
        if self.systematic is not None and self.systematic.shape == cov.shape:
            cov = cov + self.systematic  # a bias of the thrust model: not averaged down by the filter
            sigma = tuple(float(math.sqrt(max(0.0, cov[i, i]))) for i in range(cov.shape[0]))
            model_sigma = tuple(min(s, float(math.sqrt(max(0.0, self.systematic[i, i]))))
                                for i, s in enumerate(sigma))
        return CurrentEstimate(stamp=now, velocity=est.velocity, sigma=sigma, model_sigma=model_sigma,
                               samples=est.samples, valid=valid,
                               source=self.source if valid else EstimateSource.NONE,
                               covariance=tuple(tuple(float(x) for x in row) for row in cov))

    def _decode(self, cls: type[M], item: Inbound, warn_key: str) -> M | None:
        """``item``'s payload as ``cls``; None for a malformed one (counted, a warning ``warn_key``)."""
        try:
            return decode(cls, item.payload)
        except ProtocolError as exc:
            self.bad += 1
            self._warn(warn_key, f"ignoring a malformed {cls.__name__} on {item.key}: {exc}")
            return None

    def _warn(self, key: str, message: str) -> None:
        """A warning event, at most one per ``key`` every WARN_EVERY seconds (others counted)."""
        mono = time.monotonic()
        last = self._warned_at.get(key)
        if last is not None and mono - last < WARN_EVERY:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return
        self._warned_at[key] = mono
        more = self._suppressed.pop(key, 0)
        self.bus.event("warning", message + (f" ({more} similar suppressed)" if more else ""),
                       level="warning")

    # ----------------------------------------------------------------- loop
    def run(self, stop: threading.Event) -> None:
        """Handle NavState samples as they come; publish every 1 / rate seconds."""
        self.bus.subscribe(keys.nav(self.bus.vehicle), "nav")
        self.bus.subscribe(keys.plan(self.bus.vehicle), "plan")
        self.bus.subscribe(keys.dvl(self.bus.vehicle), "dvl")
        period = 1.0 / self.cfg.rate
        next_pub = time.monotonic()
        while not stop.is_set():
            item = self.bus.get(timeout=next_pub - time.monotonic())
            if item is not None:
                self.handle(item)
                for more in self.bus.drain(MAX_BATCH):
                    self.handle(more)
            mono = time.monotonic()
            if mono >= next_pub:
                self.bus.publish(keys.current(self.bus.vehicle), self.estimate(time.time()))
                next_pub += period
                if next_pub < mono:  # fell behind (e.g. suspended): skip, do not burst
                    next_pub = mono + period


def _water_from(source: EstimateSource, debug_vect: object, water_track: object) -> str:
    """Status: where a fused through-water velocity came from: ``dvl_water_track`` (the DVL
    client's Dvl), ``dvl_debug_vect`` (NavState.dvl_water_velocity), ``vehicle`` (NavState
    water_velocity), ``thrust_model``, ``command`` or ``none``."""
    if source != EstimateSource.DVL:
        return str(source)
    if debug_vect is not None:
        return "dvl_debug_vect"
    return "dvl_water_track" if water_track is not None else "vehicle"


def main(cfg: EstimatorConfig, stop: threading.Event) -> int:
    """Run the service until ``stop`` is set; 0 on a clean shutdown, 2 when the thrust model
    file cannot be used."""
    try:
        model = tm.load(cfg.model)
    except (OSError, tm.ModelError) as exc:
        log.error("thrust model %s: %s", cfg.model, exc)
        return 2
    with open_session(cfg.bus) as session:
        bus = Bus(session, cfg.vehicle, SERVICE)
        svc = EstimatorService(bus, cfg, model)
        bus.set_status(svc.status)
        try:
            bus.event("started", f"estimating the current at {cfg.rate:g} Hz (tau {cfg.tau:g} s, "
                                 f"{cfg.semantics} vehicle, thrust model {model.name})")
            svc.run(stop)
            bus.event("stopped", "estimator stopped")
        finally:
            bus.close()
    return 0
