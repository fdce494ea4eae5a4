"""The current estimate has the map's dimension from its first publication, and a 2D vehicle shows
no vertical current: the simulated 2D vehicle holds its depth with thrust, as ArduSub does, so
the thrust model (whose vertical bias is the force that holds the vehicle against its buoyancy)
reads no vertical water velocity."""

from __future__ import annotations

import time

import numpy as np
import pytest

from protocol.bus import BusConfig, Inbound
from protocol.codec import encode
from protocol.messages import NavState, Plan, VelocitySemantics
from services.estimator import thrust_model as tm
from services.estimator.service import EstimatorConfig, EstimatorService
from sim.currents import Uniform
from sim.physics import BodyState, ObstacleMap
from sim.world import World

MODEL = tm.load(str(tm.DEFAULT_MODEL))  # the shipped one: vertical bias 0.62 N
CURRENT = (-0.35, 0.35)  # [m/s] the demo's 0.5 m/s towards 135 deg
DEPTH = 2.0  # [m]


class Bus:
    vehicle, service, dropped = "uuv1", "estimator", 0

    def __init__(self) -> None:
        self.events: list[tuple[str, str]] = []

    def event(self, kind: str, message: str, **_: object) -> None:
        self.events.append((kind, message))

    def uptime(self) -> float:
        return 1.0


def service(ndim: int) -> EstimatorService:
    cfg = EstimatorConfig(bus=BusConfig(), vehicle="uuv1", ndim=ndim)
    return EstimatorService(Bus(), cfg, MODEL)  # type: ignore[arg-type]


def inbound(tag: str, msg: NavState | Plan) -> Inbound:
    return Inbound(tag, encode(msg), f"uuv/uuv1/{tag}", time.time())


def world_2d() -> World:
    return World(grid=ObstacleMap(np.zeros((40, 40), dtype=bool)), current=Uniform(2, np.array(CURRENT)),
                 state=BodyState.at((5.0, 5.0)), semantics=VelocitySemantics.OVER_GROUND, depth=DEPTH)


def fly(w: World, seconds: float, v_cmd: tuple[float, float] = (0.5, 0.3), dt: float = 0.05):
    """Fly the over-ground setpoint ``v_cmd``; yields the NavState the controller would publish."""
    for k in range(round(seconds / dt)):
        w.advance(dt, np.array(v_cmd))
        pos, vel = w.ned()
        yield NavState(stamp=1000.0 + (k + 1) * dt, position=pos, velocity=vel, attitude=(0.0, 0.0, w.yaw),
                       depth=pos[2], armed=True, mode="GUIDED", commanded=(*v_cmd, 0.0),
                       motor_pwm=w.pwm)


def test_a_2d_vehicle_holds_its_depth_with_thrust():
    w = world_2d()
    navs = list(fly(w, 20.0))
    assert navs[-1].position[2] == DEPTH
    assert w.vehicle is not None and abs(w.vehicle.state.position[2] - DEPTH) < 0.01  # [m]
    # the thrust model reads no vertical water velocity once the depth hold has settled
    vz = [tm.water_velocity(n.motor_pwm, n.attitude, MODEL)[2] for n in navs[-200:]]
    assert abs(float(np.mean(vz))) < 0.01 and max(abs(v) for v in vz) < 0.03  # [m/s], PWM steps


def test_in_3d_the_estimate_of_a_2d_vehicle_has_no_vertical_current():
    svc = service(3)
    nav = None
    for nav in fly(world_2d(), 40.0):
        svc.handle(inbound("nav", nav))
    assert nav is not None
    est = svc.estimate(nav.stamp)
    assert est.valid and est.source == "thrust_model" and len(est.velocity) == 3
    assert abs(est.velocity[2]) < 0.02  # [m/s]; 0.093 when the 2D vehicle was pinned at its depth
    assert np.hypot(est.velocity[0] - CURRENT[0], est.velocity[1] - CURRENT[1]) < 0.1


@pytest.mark.parametrize("ndim", [2, 3])
def test_the_first_estimate_has_the_maps_dimension(ndim):
    svc = service(ndim)
    first = svc.estimate(1000.0)  # before any NavState
    assert len(first.velocity) == len(first.sigma) == ndim and not first.valid
    for nav in fly(world_2d(), 2.0):  # NavStates are 3D (NED) either way
        svc.handle(inbound("nav", nav))
    later = svc.estimate(1002.0)
    assert later.samples > 0 and len(later.velocity) == len(later.sigma) == ndim
    assert later.covariance is not None and len(later.covariance) == ndim


def test_a_plan_of_another_dimension_sets_it():
    svc = service(2)
    plan3 = Plan(stamp=1.0, goal_id="g", waypoints=((1.0, 2.0, 3.0), (2.0, 2.0, 3.0)), length=1.0,
                 method="field", speed=1.0)
    svc.handle(inbound("plan", plan3))
    assert len(svc.estimate(1000.0).velocity) == 3
    assert any(kind == "warning" and "--ndim 3" in msg for kind, msg in svc.bus.events)  # type: ignore[attr-defined]
    for nav in fly(world_2d(), 1.0):
        svc.handle(inbound("nav", nav))
    assert len(svc.estimate(1001.0).velocity) == 3
    svc.handle(inbound("plan", plan3))  # the same dimension again: nothing restarts
    assert svc.filter is not None and svc.filter.samples > 0


def test_by_default_the_thrust_models_bias_is_in_the_sigma_and_said_apart():
    """The estimator's defaults report the thrust model's systematic error (docs/currents.md): sigma
    is the filter's and the model's together, model_sigma the model's part, filter_sigma the rest
    (what the launcher waits for); with the three options at 0 the sigma is the filter's alone."""
    navs = list(fly(world_2d(), 30.0))
    honest, plain = service(2), EstimatorService(
        Bus(), EstimatorConfig(bus=BusConfig(), vehicle="uuv1", ndim=2, force_rel_sigma=0.0, force_sigma=0.0,
                               thruster_rel_sigma=0.0), MODEL)  # type: ignore[arg-type]
    for nav in navs:
        honest.handle(inbound("nav", nav))
        plain.handle(inbound("nav", nav))
    h, p = honest.estimate(navs[-1].stamp), plain.estimate(navs[-1].stamp)
    assert h.source == p.source == "thrust_model" and h.velocity == p.velocity
    assert h.model_sigma is not None and p.model_sigma is None
    assert min(h.model_sigma) > 0.05  # [m/s] 20 % of the force balance and the 0.94 N residual
    assert h.filter_sigma == pytest.approx(p.sigma, abs=1e-9) and max(p.sigma) < 0.05
    assert all(s > m for s, m in zip(h.sigma, h.model_sigma, strict=True))


@pytest.mark.parametrize("on", [True, False])
def test_the_status_says_what_the_drag_fit_does(on):
    """``details.drag_fit``: per body axis learning (no water track yet) or off (``--no-drag-fit``)."""
    svc = EstimatorService(Bus(), EstimatorConfig(bus=BusConfig(), vehicle="uuv1", drag_fit=on),  # type: ignore[arg-type]
                           MODEL)
    for nav in fly(world_2d(), 1.0):
        svc.handle(inbound("nav", nav))
    d = svc.status().details["drag_fit"]
    assert d["state"] == (["learning"] * 3 if on else ["off"] * 3)
    assert d["k"] == d["model_k"] == [round(k, 4) for k in MODEL.drag]
    assert d["samples"] == [0, 0, 0] and d["refused"] == 0 and d["last_refusal"] is None
    assert (svc.selector.fit is not None) is on
