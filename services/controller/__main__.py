"""``python -m services.controller`` / ``uuv-controller``: the options of the controller
service (:mod:`services.controller.service`), parsed into a typed configuration."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from protocol.bus import LogOptions, parse_service, run_cli
from protocol.cli_args import mavlink_id, number
from protocol.mavlink import companion as ml_comp
from protocol.mavlink import link as ml_link
from protocol.messages import VELOCITY_SEMANTICS
from services.controller.core import (
    DEFAULT_SETPOINT,
    HEADING_MODES,
    INFEASIBLE_ACTIONS,
    OVERRIDE_ACTIONS,
    POSITION_VELOCITY,
    SETPOINT_KINDS,
    ControllerSettings,
)
from services.controller.navquality import NavQualitySettings
from services.controller.service import SERVICE, ControllerConfig, main


def _origin(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        vals = [float(p) for p in parts]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected LAT,LON[,ALT] in degrees and metres, got {text!r}") \
            from exc
    if len(vals) not in (2, 3) or not all(math.isfinite(v) for v in vals) \
            or not (-90 <= vals[0] <= 90 and -180 <= vals[1] <= 180):
        raise argparse.ArgumentTypeError(
            f"expected LAT,LON[,ALT]: latitude in [-90, 90], longitude in [-180, 180] [deg], "
            f"altitude [m] above sea level; got {text!r}")
    return vals[0], vals[1], vals[2] if len(vals) == 3 else 0.0


def parse_args(argv: list[str]) -> tuple[ControllerConfig, LogOptions]:
    d = ControllerSettings()
    p = argparse.ArgumentParser(prog="python -m services.controller",
                                description="current-compensating path follower, MAVLink to the vehicle")
    p.add_argument("--mavlink", default="udpin:127.0.0.1:14550", help="pymavlink connection string")
    p.add_argument("--source-system", type=mavlink_id, default=ml_link.COMPANION_SYSTEM,
                   help="MAVLink system id of the controller (default %(default)s; never the ground "
                        "station's, 255 by default: ArduSub's GCS failsafe watches that id's HEARTBEAT)")
    p.add_argument("--source-component", type=mavlink_id, default=ml_link.COMPANION_COMPONENT,
                   help="MAVLink component id (default %(default)s, MAV_COMP_ID_ONBOARD_COMPUTER)")
    p.add_argument("--signing-key", type=Path, default=None, help="MAVLink 2 signing key file (32 bytes)")
    p.add_argument("--rate", type=number(1.0, 200.0, "Hz"), default=20.0,
                   help="setpoint rate [Hz], 1 to 200 (default %(default)s)")
    p.add_argument("--max-speed", type=number(0.0, 20.0, "m/s", open_lo=True), default=d.max_speed,
                   help="top speed through the water [m/s] (default %(default)s)")
    p.add_argument("--no-compensation", action="store_true",
                   help="send v_d as is (the paper's BNNP baseline)")
    p.add_argument("--velocity-semantics", choices=VELOCITY_SEMANTICS, default=d.semantics,
                   help="what the vehicle takes a velocity setpoint to mean: over_ground (ArduSub "
                        "GUIDED and the project's simulator by default: the feasible over-ground "
                        "velocity along the path is sent) or water_relative (the paper's vehicle, a "
                        "simulator with [vehicle] velocity_semantics = \"water_relative\": "
                        "v_plan = v_d - v_cur is sent); default %(default)s")
    p.add_argument("--infeasible", choices=INFEASIBLE_ACTIONS, default=d.infeasible,
                   help="when no positive speed along the path is reachable in the current: hold "
                        "(default), continue at full speed along the path, or abort (a failsafe "
                        "event and hold for the rest of the plan)")
    p.add_argument("--on-override", choices=OVERRIDE_ACTIONS, default=d.on_override,
                   help="when someone else (a pilot, a ground station, the autopilot's failsafe) changes "
                        "the mode or disarms during a goal: suspend it until `uuv resume` (default) or "
                        "abort it (cancelled with the planner); either way no setpoints are sent and "
                        "the vehicle is never engaged again without an operator's goal or resume")
    p.add_argument("--heading", choices=HEADING_MODES, default=d.heading,
                   help="heading commanded when the goal gives none: free (the vehicle keeps its own) "
                        "or path (face along the path); default %(default)s")
    p.add_argument("--frame", choices=tuple(ml_comp.SETPOINT_FRAMES), default="local_ned",
                   help="frame of the velocity setpoints: local_ned, or body_frd (along the vehicle's "
                        "heading, ArduSub 4.5+); default %(default)s")
    p.add_argument("--setpoint", choices=SETPOINT_KINDS, default=None,
                   help="what is sent: velocity (velocity-only targets) or position_velocity (the "
                        "path point nearest the vehicle as a position target with the velocity as "
                        "its feed-forward: the autopilot's position loop holds the path; over_ground "
                        "vehicles, local_ned frame); default: by the velocity semantics "
                        f"({', '.join(f'{k}: {v}' for k, v in DEFAULT_SETPOINT.items())})")
    p.add_argument("--depth", type=number(0.0, 11000.0, "m"), default=None,
                   help="fly 2D plans at this depth [m] below the local frame's origin (position "
                        "targets' z; velocity setpoints close vz on it); default: the depth the vehicle "
                        "has when sending begins. On ArduSub give one below the surface: it re-zeroes "
                        "its depth whenever the pressure sensor reads above zero, so a vehicle held at "
                        "the surface climbs (docs/ardusub.md)")
    p.add_argument("--tolerance", type=number(0.0, 100.0, "m", open_lo=True), default=d.tolerance,
                   help="arrival radius [m] (default %(default)s)")
    p.add_argument("--current-stale", type=number(0.0, 3600.0, "s", open_lo=True),
                   default=d.current_stale, help="estimate age that raises a warning [s]")
    p.add_argument("--current-hold", type=number(0.0, 3600.0, "s", open_lo=True),
                   default=d.current_hold,
                   help="after that the current is unknown: hold position until estimates return [s]")
    p.add_argument("--uncertainty-gain", type=number(0.0, 100.0, ""), default=d.uncertainty_gain,
                   help="slow down for an uncertain current: the plan's v_d is scaled by "
                        "max(0, 1 - K max(0, sigma - floor) / speed) (0 = off; default %(default)s)")
    p.add_argument("--uncertainty-floor", type=number(0.0, 10.0, "m/s"), default=d.uncertainty_floor,
                   help="sigma of a settled estimate, which costs no speed [m/s] (default %(default)s)")
    p.add_argument("--sigma-growth", type=number(0.0, 10.0, "m/s per s"), default=d.sigma_growth,
                   help="the estimate's sigma grows this much per second of its age [m/s per s] "
                        "(default %(default)s)")
    p.add_argument("--nav-slow-ratio", type=number(0.0, 10.0, ""), default=d.nav.slow_ratio,
                   help="the autopilot EKF's horizontal position test ratio (EKF_STATUS_REPORT) above which "
                        "the controller slows; a hold ends at or below it (default %(default)s)")
    p.add_argument("--nav-hold-ratio", type=number(0.0, 10.0, "", open_lo=True), default=d.nav.hold_ratio,
                   help="the ratio at which it holds: zero velocity, the goal kept (default %(default)s)")
    p.add_argument("--dvl-timeout", type=number(0.0, 60.0, "s"), default=d.dvl_timeout,
                   help="when the autopilot navigates on a DVL (EK3_SRC1_POSXY or _VELXY 6, external "
                        "navigation): no valid bottom track on the bus for this long holds the vehicle "
                        "[s] (0 = never; default %(default)s)")
    p.add_argument("--link-timeout", type=number(0.0, 60.0, "s", open_lo=True), default=d.link_timeout,
                   help="no vehicle HEARTBEAT for this long: link lost, no setpoints [s] "
                        "(default %(default)s)")
    p.add_argument("--ekf-origin", type=_origin, default=None, metavar="LAT,LON[,ALT]",
                   help="when the vehicle has no EKF origin (no GPS), set this one by "
                        "SET_GPS_GLOBAL_ORIGIN [deg, deg, m above sea level]")
    p.add_argument("--fs-pilot-input", type=int, choices=(0, 1, 2), default=None,
                   help="set ArduSub's FS_PILOT_INPUT (0 disabled, 1 warn only, 2 disarm) when the "
                        "vehicle appears; default: leave it as it is (it is reported in the status)")
    p.add_argument("--autopilot-text-period", type=number(0.0, 3600.0, "s"), default=10.0,
                   help="the same autopilot STATUSTEXT becomes an event at most once per this [s]")
    p.add_argument("--tlog", type=Path, default=None, metavar="FILE",
                   help="keep every MAVLink packet sent and received in this .tlog file")
    a = parse_service(p, SERVICE, argv)
    ns = a.ns
    try:
        key = ml_link.load_signing_key(ns.signing_key) if ns.signing_key else None
        if ns.setpoint == POSITION_VELOCITY and ns.frame != "local_ned":
            raise ValueError("--setpoint position_velocity sends its targets in local_ned; drop --frame "
                             f"{ns.frame}")
        if not ns.nav_slow_ratio < ns.nav_hold_ratio:
            raise ValueError(f"--nav-slow-ratio {ns.nav_slow_ratio:g} must be below --nav-hold-ratio "
                             f"{ns.nav_hold_ratio:g}")
        if ns.tlog is not None and not ns.tlog.resolve().parent.is_dir():
            raise ValueError(f"--tlog {ns.tlog}: its folder does not exist; create it or give another path")
    except (OSError, ValueError) as exc:
        p.error(str(exc))
    try:
        settings = ControllerSettings(compensation=not ns.no_compensation, max_speed=ns.max_speed,
                                    tolerance=ns.tolerance, current_stale=ns.current_stale,
                                    current_hold=ns.current_hold, link_timeout=ns.link_timeout,
                                    dvl_timeout=ns.dvl_timeout,
                                    semantics=ns.velocity_semantics, infeasible=ns.infeasible,
                                    uncertainty_gain=ns.uncertainty_gain,
                                    sigma_growth=ns.sigma_growth, heading=ns.heading,
                                    uncertainty_floor=ns.uncertainty_floor,
                                    on_override=ns.on_override, setpoint=ns.setpoint, depth=ns.depth,
                                    nav=NavQualitySettings(slow_ratio=ns.nav_slow_ratio,
                                                           hold_ratio=ns.nav_hold_ratio,
                                                           resume_ratio=ns.nav_slow_ratio,
                                                           good_ratio=0.8 * ns.nav_slow_ratio))
    except ValueError as exc:
        p.error(str(exc))
    cfg = ControllerConfig(
        bus=a.bus, vehicle=a.vehicle, mavlink=ns.mavlink,
        source_system=ns.source_system, source_component=ns.source_component, signing_key=key,
        rate=ns.rate, ekf_origin=ns.ekf_origin, fs_pilot_input=ns.fs_pilot_input,
        text_period=ns.autopilot_text_period, tlog=ns.tlog, settings=settings, frame=ns.frame,
    )
    return cfg, a.log


def cli(argv: list[str] | None = None) -> int:
    """The ``uuv-controller`` console script."""
    return run_cli(SERVICE, parse_args, main, argv)


if __name__ == "__main__":
    sys.exit(cli())
