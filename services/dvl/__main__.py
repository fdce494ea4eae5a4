"""``python -m services.dvl``: the DVL client service (see services.dvl.service)."""

from __future__ import annotations

import argparse
import sys

from protocol.bus import LogOptions, parse_service, run_cli
from protocol.cli_args import number, positive
from services.dvl.service import SERVICE, TRACKING, DvlClientConfig, main


def parse_args(argv: list[str]) -> tuple[DvlClientConfig, LogOptions]:
    d = DvlClientConfig.__dataclass_fields__
    p = argparse.ArgumentParser(prog="python -m services.dvl",
                                description="Water Linked DVL client: the DVL's TCP JSON reports in, Dvl out")
    p.add_argument("--host", default=d["host"].default,
                   help="the DVL's address (default %(default)s, the A50's fallback address)")
    p.add_argument("--port", type=int, default=d["port"].default, help="its TCP port (default %(default)s)")
    p.add_argument("--tracking", choices=TRACKING, default=d["tracking"].default,
                   help="on each connection: keep the device's range mode, or set bottom tracking (auto) "
                        "or water tracking (wt) (default %(default)s)")
    p.add_argument("--silence", type=positive, default=d["silence"].default,
                   help="the link is lost after this long without data [s] (default %(default)s)")
    p.add_argument("--mavlink", default=None, metavar="URL",
                   help="feed the autopilot's EKF on this MAVLink link (pymavlink connection string): "
                        "VISION_POSITION_DELTA and DISTANCE_SENSOR, as BlueOS's DVL extension does")
    p.add_argument("--no-feed-autopilot", action="store_true",
                   help="do not feed the autopilot even with --mavlink (another feeder, e.g. BlueOS's "
                        "DVL extension, does)")
    p.add_argument("--heading-offset", type=number(-30.0, 30.0, "deg"), default=d["heading_offset"].default,
                   metavar="DEG",
                   help="the autopilot's heading error (its heading minus the true one, clockwise "
                        "positive) taken out of the fed displacements [deg] (default %(default)s; "
                        "docs/dvl.md, \"Heading alignment\")")
    a = parse_service(p, SERVICE, argv)
    ns = a.ns
    if not 1 <= ns.port <= 65535:
        p.error("--port must be a TCP port in [1, 65535]")
    cfg = DvlClientConfig(bus=a.bus, vehicle=a.vehicle, host=ns.host, port=ns.port,
                          tracking=ns.tracking, silence=ns.silence, mavlink=ns.mavlink,
                          feed_autopilot=not ns.no_feed_autopilot, heading_offset=ns.heading_offset)
    return cfg, a.log


def cli(argv: list[str] | None = None) -> int:
    """The ``uuv-dvl`` console script."""
    return run_cli(SERVICE, parse_args, main, argv)


if __name__ == "__main__":
    sys.exit(cli())
