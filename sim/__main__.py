"""``python -m sim``: the SITL vehicle simulator (see sim.service)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from protocol.bus import LogOptions, parse_service, run_cli
from protocol.cli_args import rate
from sim.service import DEFAULT_MAVLINK, SERVICE, SimConfig, main


def parse_args(argv: list[str]) -> tuple[SimConfig, LogOptions]:
    p = argparse.ArgumentParser(prog="python -m sim",
                                description="SITL UUV simulator that looks like ArduSub over MAVLink 2")
    p.add_argument("--scenario", type=Path, required=True, help="scenario TOML file")
    p.add_argument("--mavlink", default=DEFAULT_MAVLINK,
                   help="pymavlink connection string of the vehicle link (default %(default)s)")
    p.add_argument("--gcs", action="append", default=None, metavar="URL",
                   help="one more MAVLink endpoint for a ground station, e.g. udpin:127.0.0.1:14551 or "
                        "tcpin:127.0.0.1:5763 (as ArduSub's spare serial ports); repeatable")
    p.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing key (32 raw bytes or 64 hex characters); "
                        "unsigned setpoints and commands are then refused")
    p.add_argument("--system-id", type=int, default=1, help="MAVLink system id (default %(default)s)")
    p.add_argument("--ekf-delay", type=float, default=None, metavar="S",
                   help="seconds after boot without a position estimate (GUIDED refused); "
                        "default: the scenario's [sim] ekf_delay_s, else 2")
    p.add_argument("--dvl-port", type=int, default=None, metavar="PORT",
                   help="serve the simulated DVL A50 (Water Linked TCP JSON protocol) on 127.0.0.1:PORT "
                        "(0: any free port); default: the scenario's [sim] dvl_port, else none")
    p.add_argument("--rate", type=rate(1.0, 1000.0), default=50.0, help="physics/MAVLink loop rate [Hz]")
    p.add_argument("--radius", type=float, default=None, metavar="M",
                   help="the hull's radius [m]: a collision when the disc/ball overlaps an obstacle cell "
                        "(0: the point rule); default: the scenario's [vehicle] radius, else 0")
    p.add_argument("--truth-hz", type=rate(1.0, 1000.0), default=20.0, help="Truth publication rate [Hz]")
    a = parse_service(p, SERVICE, argv)
    ns = a.ns
    if not 1 <= ns.system_id <= 255:
        p.error("--system-id must lie in 1..255")
    if ns.ekf_delay is not None and not (math.isfinite(ns.ekf_delay) and 0.0 <= ns.ekf_delay <= 600.0):
        p.error("--ekf-delay must lie in [0, 600] s")
    if ns.radius is not None and not (math.isfinite(ns.radius) and 0.0 <= ns.radius <= 100.0):
        p.error("--radius must lie in [0, 100] m")
    if ns.dvl_port is not None and not 0 <= ns.dvl_port <= 65535:
        p.error("--dvl-port must be a TCP port in [0, 65535]")
    cfg = SimConfig(bus=a.bus, vehicle=a.vehicle, scenario=ns.scenario,
                    mavlink=ns.mavlink, gcs=tuple(ns.gcs or ()), signing_key=ns.signing_key, rate=ns.rate,
                    truth_hz=ns.truth_hz, system_id=ns.system_id, ekf_delay=ns.ekf_delay,
                    dvl_port=ns.dvl_port, radius=ns.radius)
    return cfg, a.log


def cli(argv: list[str] | None = None) -> int:
    """The ``uuv-sim`` console script."""
    return run_cli(SERVICE, parse_args, main, argv)


if __name__ == "__main__":
    sys.exit(cli())
