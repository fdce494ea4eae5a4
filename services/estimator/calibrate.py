"""Identify the thrust model of :mod:`services.estimator.thrust_model` on the vehicle, in still water.

    python -m services.estimator.calibrate --mavlink udpin:127.0.0.1:PORT --out FILE [--frame vectored]
        [--samples SAMPLES.jsonl]          # also keep the steady samples
    python -m services.estimator.calibrate --refit SAMPLES.jsonl --out FILE   # fit again, no flight

The tool speaks MAVLink 2 (dialect ardupilotmega, :mod:`protocol.mavlink`) to an ArduSub vehicle:
it waits for the vehicle's HEARTBEAT, asks for SERVO_OUTPUT_RAW, LOCAL_POSITION_NED and ATTITUDE at
``--rate`` [Hz] (MAV_CMD_SET_MESSAGE_INTERVAL), switches to GUIDED (retrying while ArduSub refuses it
for want of a position, about 30 s after boot), arms, dives ``--depth`` [m] and flies the legs of
:data:`LEGS`: over-ground velocity targets (SET_POSITION_TARGET_LOCAL_NED, MAV_FRAME_LOCAL_NED,
velocity only) held ``--leg`` [s] each, forward, lateral and diagonal at three speeds, both ways,
separated by ``--pause`` [s] at zero. ArduSub holds its heading in GUIDED, so north is forward and
east is right (the fit uses the measured attitude anyway). The last ``--window`` [s] of each leg
are the steady part: there the thrust balances the drag on the water-relative velocity, which in
still water is the EKF's over-ground velocity. :func:`services.estimator.thrust_model.fit_drag`
fits the per-axis quadratic drag coefficients by least squares and the model is written as TOML
(format: :mod:`services.estimator.thrust_model`). It then disarms. Every wait is bounded; the tool
sends a GCS HEARTBEAT every second (ArduSub's ``FS_GCS_ENABLE``).

Exit status: 0 written, 1 the vehicle did not answer or refused, 2 bad arguments.
Run it in still water only (SIM_WIND_SPD 0 on SITL): a current biases the fit. On SITL start ArduSub
with ``FS_PILOT_INPUT 0`` (no pilot input failsafe); about 4.5 min including the ~40 s until GUIDED
is accepted. The shipped model came from
``sitl.process.start``'s instance and ``--samples tests/data/ardusub/calibration_samples.jsonl``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from protocol import vehicle_session as vs
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link
from services.estimator import thrust_model as tm

#: Velocity legs [m/s] (north, east, down): forward, lateral, diagonal at 3 speeds, both ways.
LEGS: tuple[tuple[float, float, float], ...] = tuple(
    (s * dn, s * de, 0.0)
    for s in (0.3, 0.6, 1.0)
    for dn, de in ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0),
                   (math.sqrt(0.5), math.sqrt(0.5)), (-math.sqrt(0.5), -math.sqrt(0.5)))
)

_SERVO = ml_link.mav2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW
_LPOS = ml_link.mav2.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_ATT = ml_link.mav2.MAVLINK_MSG_ID_ATTITUDE


class VehicleError(RuntimeError):
    """The vehicle did not answer in time or refused a command."""


@dataclass
class Link:
    """A bounded, single-threaded MAVLink client of one ArduSub vehicle (GCS side): it owns the
    socket; what the vehicle's messages mean and what to send when (the vehicle's ids, the GCS
    HEARTBEAT, a command's retries until its COMMAND_ACK) is
    :class:`protocol.vehicle_session.VehicleSession`."""

    url: str
    clock: Callable[[], float] = time.monotonic
    conn: object = None
    session: vs.VehicleSession = field(default_factory=lambda: vs.VehicleSession(
        source_system=ml_link.GCS_SYSTEM, source_component=ml_link.GCS_COMPONENT))
    on_sample: Callable[[Link], None] | None = None  # called on every LOCAL_POSITION_NED
    on_sim_state: Callable[[vs.SimState], None] | None = None  # called on every SIM_STATE (SITL's truth)

    # what the session has read of the vehicle (None before the first)
    @property
    def target(self) -> int:
        return self.session.target_system or 0

    @property
    def pwm(self) -> tuple[int, ...] | None:  # SERVO_OUTPUT_RAW servo1.. [us]
        return self.session.pwm

    @property
    def velocity(self) -> tuple[float, float, float] | None:  # LOCAL_POSITION_NED vx, vy, vz [m/s]
        return self.session.velocity if self.session.have_position else None

    @property
    def position(self) -> tuple[float, float, float] | None:  # [m]
        return self.session.position if self.session.have_position else None

    @property
    def attitude(self) -> tuple[float, float, float] | None:  # roll, pitch, yaw [rad]
        return self.session.attitude if self.session.have_attitude else None

    @property
    def texts(self) -> list[str]:
        return [text for _, _, text in self.session.texts]

    def open(self, timeout: float = 60.0) -> Link:
        """Connect (retried while the peer is not listening) and wait for the vehicle's HEARTBEAT."""
        end = self.clock() + timeout
        for _ in range(1_000_000):
            if self.clock() >= end:
                break
            if self.conn is None:
                try:
                    self.conn = ml_link.connect(self.url, source_system=self.session.source_system,
                                                source_component=self.session.source_component)
                except OSError:  # e.g. tcp: the vehicle does not listen yet
                    self.pump(min(0.5, max(0.0, end - self.clock())))
                    continue
            self.pump(min(0.5, max(0.0, end - self.clock())))
            if self.session.target_system is not None:
                return self
        raise VehicleError(f"no submarine HEARTBEAT on {self.url} within {timeout:.0f} s")

    def close(self) -> None:
        if self.conn is not None:
            self.conn.close()  # type: ignore[attr-defined]

    def send(self, msg: object) -> None:
        self.conn.mav.send(msg)  # type: ignore[attr-defined]

    def _flush(self) -> None:
        """Send what the session says is due (the GCS HEARTBEAT, command attempts)."""
        for msg in self.session.due(self.clock()):
            try:
                self.send(msg)
            except OSError:
                pass  # udpin: no peer yet

    def pump(self, duration: float) -> None:
        """Read and dispatch messages for ``duration`` [s] (waits without a connection)."""
        end = self.clock() + duration
        for _ in range(1_000_000):
            self._flush()
            left = end - self.clock()
            if left <= 0.0:
                return
            if self.conn is None:
                time.sleep(min(0.05, left))
                continue
            msg = self.conn.recv_match(blocking=True, timeout=min(0.05, left))  # type: ignore[attr-defined]
            if msg is not None:
                self._dispatch(msg)

    def _dispatch(self, msg: object) -> None:
        """Read one message through the session; the hooks see its samples."""
        for ev in self.session.handle(msg, self.clock()):
            if isinstance(ev, vs.Position) and self.on_sample is not None:
                self.on_sample(self)
            elif isinstance(ev, vs.SimState) and self.on_sim_state is not None:
                self.on_sim_state(ev)

    def command(self, build: Callable[[int], object], command: int, timeout: float = 3.0) -> int:
        """Send the COMMAND_LONG ``build(confirmation)`` until its COMMAND_ACK (the session's
        attempts) and return its result (-1 if none came within ``timeout`` [s])."""
        self.session.begin_command(command, build, self.clock() + timeout)
        end = self.clock() + timeout + 0.1
        for _ in range(10_000):
            if self.session.command_done(command) or self.clock() >= end:
                break
            self.pump(0.05)
        result = self.session.command_result(command)
        return -1 if result is None else result

    def request(self, message_id: int, rate_hz: float) -> int:
        """MAV_CMD_SET_MESSAGE_INTERVAL: ``message_id`` at ``rate_hz``; the COMMAND_ACK's result."""
        t, c = self.target, self.session.target_component
        return self.command(lambda conf: ml_comp.message_interval_command(t, c, message_id, 1.0 / rate_hz,
                                                                          confirmation=conf),
                            ml_link.mav2.MAV_CMD_SET_MESSAGE_INTERVAL)

    def set_param(self, name: str, value: float) -> None:
        self.send(ml_comp.param_set(self.target, self.session.target_component, name, value))
        self.pump(0.2)

    def get_param(self, name: str, timeout: float = 3.0) -> float | None:
        """PARAM_REQUEST_READ ``name``; its PARAM_VALUE, or None."""
        self.session.params.pop(name, None)
        self.send(ml_comp.param_request_read(self.target, self.session.target_component, name))
        end = self.clock() + timeout
        for _ in range(10_000):
            if name in self.session.params or self.clock() >= end:
                break
            self.pump(0.05)
        return self.session.params.get(name)

    def guided_and_arm(self, timeout: float = 120.0) -> None:
        """GUIDED (retried every 2 s: refused until the EKF has a position), then arm."""
        t, c = self.target, self.session.target_component
        end = self.clock() + timeout
        ok = False
        for _ in range(10_000):
            if self.clock() >= end:
                break
            r = self.command(lambda conf: ml_comp.set_mode_command(t, c, "GUIDED", confirmation=conf),
                             ml_link.mav2.MAV_CMD_DO_SET_MODE)
            if r == ml_link.mav2.MAV_RESULT_ACCEPTED:
                ok = True
                break
            self.pump(2.0)
        if not ok:
            raise VehicleError(f"GUIDED refused for {timeout:.0f} s: {self.texts[-3:]}")
        for force in (False, True):
            r = self.command(lambda conf, f=force: ml_comp.arm_command(t, c, True, force=f,
                                                                       confirmation=conf),
                             ml_link.mav2.MAV_CMD_COMPONENT_ARM_DISARM)
            if r == ml_link.mav2.MAV_RESULT_ACCEPTED:
                return
            self.pump(1.0)
        raise VehicleError(f"arming refused: {self.texts[-3:]}")

    def disarm(self) -> None:
        t, c = self.target, self.session.target_component
        self.command(lambda conf: ml_comp.arm_command(t, c, False, confirmation=conf),
                     ml_link.mav2.MAV_CMD_COMPONENT_ARM_DISARM)

    def fly(self, v_ned: Sequence[float], duration: float, rate_hz: float = 10.0) -> None:
        """Send the over-ground velocity target ``v_ned`` [m/s] at ``rate_hz`` for ``duration`` [s]."""
        end = self.clock() + duration
        for _ in range(int(duration * rate_hz) + 2):
            if self.clock() >= end:
                return
            self.send(ml_comp.velocity_setpoint(self.target, self.session.target_component, v_ned))
            self.pump(min(1.0 / rate_hz, max(0.0, end - self.clock())))


@dataclass
class Recorder:
    """Collects (time, PWMs, EKF velocity, attitude) samples, tagged with the current leg."""

    clock: Callable[[], float] = time.monotonic
    leg: int = -1
    samples: list[tuple[int, float, tuple[int, ...], tuple[float, ...], tuple[float, ...]]] = \
        field(default_factory=list)

    def __call__(self, link: Link) -> None:
        if link.pwm is not None and link.attitude is not None and link.velocity is not None:
            self.samples.append((self.leg, self.clock(), link.pwm, link.velocity, link.attitude))


def fly_legs(link: Link, legs: Sequence[Sequence[float]], *, leg_s: float, pause_s: float,
             window_s: float, depth: float, log: Callable[[str], None] = print) -> list[tm.SteadySample]:
    """Dive, fly ``legs`` and return the steady samples (last ``window_s`` [s] of each leg)."""
    rec = Recorder(clock=link.clock)
    link.on_sample = rec
    if depth > 0.0:
        log(f"diving {depth:.1f} m")
        link.fly((0.0, 0.0, 0.5), depth / 0.5)
        link.fly((0.0, 0.0, 0.0), 3.0)
    starts: list[float] = []
    for i, v in enumerate(legs):
        rec.leg = i
        starts.append(link.clock())
        log(f"leg {i + 1}/{len(legs)}: v = ({v[0]:+.2f}, {v[1]:+.2f}, {v[2]:+.2f}) m/s")
        link.fly(v, leg_s)
        rec.leg = -1
        link.fly((0.0, 0.0, 0.0), pause_s)
    link.on_sample = None
    out = []
    for leg, t, pwm, vel, att in rec.samples:
        if leg >= 0 and t >= starts[leg] + leg_s - window_s:
            out.append(tm.SteadySample(pwm=pwm[:6], v_ned=vel, attitude=att, leg=leg))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m services.estimator.calibrate",
                                description="identify the thrust/drag model of the vehicle in still water")
    p.add_argument("--mavlink", default="udpin:0.0.0.0:14550",
                   help="pymavlink connection string (default %(default)s)")
    p.add_argument("--out", required=True, type=Path, help="vehicle model file to write (TOML)")
    p.add_argument("--frame", default="vectored", choices=sorted(tm.FRAMES), help="motor frame")
    p.add_argument("--name", default="ArduSub vectored (calibrated)", help="model name written to the file")
    p.add_argument("--rate", type=float, default=20.0, help="telemetry rate [Hz] (default %(default)s)")
    p.add_argument("--leg", type=float, default=10.0, help="duration of a leg [s] (default %(default)s)")
    p.add_argument("--window", type=float, default=4.0, help="steady window at the end of a leg [s]")
    p.add_argument("--pause", type=float, default=2.0, help="zero-velocity pause between legs [s]")
    p.add_argument("--depth", type=float, default=2.0, help="dive this deep first [m] (0: stay)")
    p.add_argument("--timeout", type=float, default=120.0, help="wait for GUIDED at most [s]")
    p.add_argument("--samples", type=Path, help="also write the steady samples here (JSON lines)")
    p.add_argument("--refit", type=Path, help="no flight: fit the samples of an earlier --samples file")
    ns = p.parse_args(argv)
    if not (0.0 < ns.window < ns.leg) or ns.rate <= 0.0 or ns.pause < 0.0 or ns.depth < 0.0:
        p.error("need 0 < --window < --leg, --rate > 0, --pause >= 0, --depth >= 0")
    if ns.refit is not None:
        samples = [tm.SteadySample(pwm=tuple(d["pwm"]), v_ned=tuple(d["v_ned"]),
                                   attitude=tuple(d["attitude"]), leg=int(d["leg"]))
                   for d in (json.loads(line) for line in ns.refit.read_text().splitlines() if line.strip())]
    else:
        link = Link(ns.mavlink)
        try:
            link.open()
            for mid in (_SERVO, _LPOS, _ATT):
                link.request(mid, ns.rate)
            link.guided_and_arm(ns.timeout)
            samples = fly_legs(link, LEGS, leg_s=ns.leg, pause_s=ns.pause, window_s=ns.window,
                               depth=ns.depth, log=lambda s: print(s, file=sys.stderr))
            link.fly((0.0, 0.0, 0.0), 1.0)
            link.disarm()
        except VehicleError as exc:
            print(f"calibrate: {exc}", file=sys.stderr)
            return 1
        finally:
            link.close()
        if ns.samples is not None:
            ns.samples.write_text("".join(
                json.dumps({"leg": s.leg, "pwm": list(s.pwm), "v_ned": list(s.v_ned),
                            "attitude": list(s.attitude)}) + "\n" for s in samples))
    try:
        model = tm.fit_drag(samples, tm.FRAMES[ns.frame], name=ns.name)
    except ValueError as exc:
        print(f"calibrate: fit failed: {exc}", file=sys.stderr)
        return 1
    ns.out.write_text(tm.dumps(model, comment=f"calibrate: {len(samples)} steady samples, "
                                              f"{len(LEGS)} legs, rms residual {model.fit_rms:.3f} N"))
    print(f"wrote {ns.out}: drag = {model.drag} N/(m/s)^2, rms residual {model.fit_rms:.3f} N",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
