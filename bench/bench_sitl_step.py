"""Measure ArduSub SITL's GUIDED step response: 1 m/s north over ground for 10 s, in still water.

    python bench/bench_sitl_step.py [--speed 1.0] [--duration 10] [--json OUT]

Starts ArduSub SITL (``$ARDUSUB_SITL --model vectored`` (sitl/process.py), reads the
parameters the GUIDED velocity loop uses (PARAM_REQUEST_READ), dives 2 m, then commands the
velocity and records the true velocity (SIM_STATE on SERIAL1) and the EKF's (LOCAL_POSITION_NED)
and the motor PWMs (SERVO_OUTPUT_RAW). Prints the rise times and the top of the response, and the
time series at 0.5 s. The numbers are the fixtures of tests/unit/sim/test_hydro.py.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from protocol import vehicle_session as vs
from protocol.mavlink import link as ml_link
from services.estimator.calibrate import Link, VehicleError
from sitl import process

PARAMS = ["PSC_VELXY_P", "PSC_VELXY_I", "PSC_VELXY_D", "PSC_VELXY_IMAX", "PSC_VELXY_FLTE",
          "PSC_VELXY_FLTD", "PSC_VELXY_FF", "PSC_POSXY_P", "PSC_ANGLE_MAX", "ANGLE_MAX",
          "PSC_VELZ_P", "PSC_VELZ_I", "PSC_VELZ_IMAX", "PSC_POSZ_P", "PSC_ACCZ_P", "PSC_ACCZ_I",
          "PSC_ACCZ_D", "PSC_ACCZ_FF", "PSC_ACCZ_IMAX", "PSC_JERK_XY", "PSC_JERK_Z", "PILOT_SPEED_UP",
          "PILOT_SPEED_DN", "PILOT_ACCEL_Z", "WPNAV_ACCEL", "WPNAV_SPEED", "SCHED_LOOP_RATE",
          "MOT_PWM_MIN", "MOT_PWM_MAX", "MOT_FV_CPLNG_K", "FRAME_CONFIG", "SIM_BUOYANCY",
          "FS_PILOT_INPUT", "FS_GCS_ENABLE", "SIM_WIND_SPD", "SIM_WIND_DIR"]


class SimState(threading.Thread):
    """Reads SIM_STATE (true NED velocity [m/s]) from SERIAL1 in the background, through its own
    :class:`Link` (one thread per connection)."""

    def __init__(self, url: str) -> None:
        super().__init__(daemon=True)
        self.link = Link(url, session=vs.VehicleSession(source_system=254,
                                                        source_component=ml_link.GCS_COMPONENT))
        self.latest: tuple[float, ...] | None = None  # t, vn, ve, vd [m/s], yaw [rad]
        self.stop = threading.Event()

    def _on_sim_state(self, ev: vs.SimState) -> None:
        self.latest = (time.monotonic(), *ev.velocity, ev.yaw)

    def run(self) -> None:
        link = self.link
        link.on_sim_state = self._on_sim_state
        try:
            link.open(timeout=50.0)
            while not self.stop.is_set():
                link.request(ml_link.mav2.MAVLINK_MSG_ID_SIM_STATE, 20.0)  # again every 2 s
                link.pump(2.0)
        except (VehicleError, OSError):  # no SITL, or it stopped under the link
            return
        finally:
            link.close()


def connect(sitl: process.SitlProcess) -> tuple[Link, SimState]:
    """The GUIDED link on SERIAL0 (motor outputs, EKF velocity and attitude at 20 Hz) and the true
    velocity from SERIAL1."""
    link = Link(f"udpin:127.0.0.1:{sitl.serial0_udp_port}").open()
    truth = SimState(sitl.sim_state_url)
    truth.start()
    for name in ("SERVO_OUTPUT_RAW", "LOCAL_POSITION_NED", "ATTITUDE"):
        link.request(getattr(ml_link.mav2, f"MAVLINK_MSG_ID_{name}"), 20.0)
    return link, truth


def finish(link: Link, truth: SimState) -> None:
    """Stop, disarm, close both links."""
    link.on_sample = None
    link.fly((0.0, 0.0, 0.0), 1.0)
    link.disarm()
    truth.stop.set()
    link.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--json", type=Path)
    ns = ap.parse_args()
    with process.start(params={"FS_PILOT_INPUT": 0}) as sitl:
        link, truth = connect(sitl)
        params = {n: link.get_param(n) for n in PARAMS}
        print(json.dumps(params))
        link.guided_and_arm()
        link.fly((0.0, 0.0, 0.5), 4.0)
        link.fly((0.0, 0.0, 0.0), 6.0)
        settled = {"true": truth.latest, "ekf": link.velocity, "pwm": link.pwm, "att": link.attitude}
        print("before the step:", settled)
        rows: list[dict[str, object]] = []
        t0 = time.monotonic()

        def sample(lk: Link) -> None:
            if truth.latest is not None:
                rows.append({"t": round(time.monotonic() - t0, 3), "true": truth.latest[1:],
                             "ekf": lk.velocity, "pwm": lk.pwm[:6] if lk.pwm else None,
                             "att": lk.attitude, "pos": lk.position})

        link.on_sample = sample
        link.fly((ns.speed, 0.0, 0.0), ns.duration)
        finish(link, truth)
    for r in rows[::10]:
        print(r)
    vn = [(r["t"], r["true"][0]) for r in rows]  # type: ignore[index]
    for frac in (0.5, 0.9, 0.95):
        t = next((t for t, v in vn if v >= frac * ns.speed), None)
        print(f"t to {frac:.0%}: {t}")
    print(f"max vn {max(v for _, v in vn):.3f}, final vn {vn[-1][1]:.3f}")
    if ns.json:
        ns.json.write_text(json.dumps({"params": params, "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
