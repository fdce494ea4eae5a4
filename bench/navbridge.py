"""A NavState publisher built from the simulator's MAVLink telemetry, for the estimate benchmark's
comparisons (bench/bench_estimate.py): it can leave out ``motor_pwm`` and put the setpoint in
``commanded`` (an older controller's NavState), which the real controller never does.

:class:`NavBridge` is a GCS-side MAVLink session (services.estimator.calibrate.Link: HEARTBEAT,
COMMAND_ACKs, GUIDED, arming, velocity targets) that, on every LOCAL_POSITION_NED, publishes a
NavState on ``uuv/{v}/nav`` with ``motor_pwm`` (the latest SERVO_OUTPUT_RAW, servo1..8) and
``dvl_water_velocity`` (the latest DEBUG_VECT ``DVL_WATER`` water track in NED, at most
:data:`protocol.vehicle_session.DVL_MAX_AGE` old), as the controller does: both read by its
:class:`protocol.vehicle_session.VehicleSession`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from protocol.mavlink import ardusub as ml_sub
from protocol.messages import NavState
from services.estimator.calibrate import Link

RATE_HZ = 20.0  # [Hz] LOCAL_POSITION_NED, ATTITUDE, SERVO_OUTPUT_RAW requested at this rate


@dataclass
class NavBridge(Link):
    publish: Callable[[NavState], None] | None = None
    published: list[NavState] = field(default_factory=list)
    send_pwm: bool = True  # motor_pwm in the NavStates
    commanded: tuple[float, float, float] | None = None  # NavState.commanded (today's controller's field)

    def start(self, dvl: bool = False) -> None:
        """Ask for the telemetry (and the water track) at :data:`RATE_HZ`; publish from now on."""
        for mid in (ml_sub.TELEMETRY["LOCAL_POSITION_NED"], ml_sub.TELEMETRY["ATTITUDE"],
                    ml_sub.SERVO_OUTPUT_RAW):
            self.request(mid, RATE_HZ)
        self.on_sample = self._on_sample

    def _on_sample(self, link: Link) -> None:
        if self.publish is None or self.position is None or self.velocity is None:
            return
        st = self.session.state(self.clock(), time.time())
        nav = NavState(stamp=st.stamp, position=st.position, velocity=st.velocity, attitude=st.attitude,
                       depth=st.position[2], armed=st.armed, mode=st.mode,
                       motor_pwm=st.motor_pwm if self.send_pwm else None,
                       dvl_water_velocity=st.dvl_water_velocity, commanded=self.commanded)
        self.published.append(nav)
        self.publish(nav)


@dataclass
class Flight:
    """What :func:`fly_and_estimate` saw: (seconds since engaging, estimate, true current) at
    each CurrentEstimate, and the NavStates published."""

    samples: list[tuple[float, object, tuple[float, ...]]]
    navs: list[NavState]


def fly_and_estimate(stack: object, *, velocity: tuple[float, float, float] = (1.0, 0.0, 0.0),
                     duration: float = 20.0, send_pwm: bool = True, send_command: bool = False) -> Flight:
    """With ``stack`` (bench.support.harness.Stack: router, sim and estimator running, observer
    connected, vehicle ready): GUIDED, arm, then fly ``velocity`` [m/s] over ground for
    ``duration`` [s] while publishing NavStates built from the telemetry (from arming on: the
    estimator sees only the flight). ``send_pwm``, ``send_command``: put ``motor_pwm`` / today's
    ``commanded`` (the setpoint) in the NavStates. Disarms at the end."""
    from protocol import keys
    from protocol.codec import encode

    st = stack
    bridge = NavBridge(url=f"udpin:127.0.0.1:{st.mavlink_port}", send_pwm=send_pwm,  # type: ignore[attr-defined]
                       commanded=velocity if send_command else None)
    try:
        bridge.open(timeout=30.0)
        bridge.start()
        bridge.on_sample = None
        bridge.guided_and_arm(timeout=30.0)
        key = keys.nav(st.vehicle)  # type: ignore[attr-defined]
        bridge.publish = lambda nav: st.put(key, encode(nav))  # type: ignore[attr-defined]
        bridge.on_sample = bridge._on_sample
        n_cur = len(st.rec.snapshot("current"))  # type: ignore[attr-defined]
        t0 = time.time()
        bridge.fly(velocity, duration, rate_hz=20.0)
        bridge.on_sample = None
        bridge.pump(0.5)  # the last estimates
        bridge.disarm()
    finally:
        bridge.close()
    truth = st.rec.snapshot("truth")  # type: ignore[attr-defined]
    out = []
    for est in st.rec.snapshot("current")[n_cur:]:  # type: ignore[attr-defined]
        if est.stamp < t0:
            continue
        true = min(truth, key=lambda t: abs(t.stamp - est.stamp)).current if truth else ()
        out.append((est.stamp - t0, est, tuple(true)))
    return Flight(out, list(bridge.published))
