"""``python -m services.estimator``: the current estimator service (see services.estimator.service).

``python -m services.estimator calibrate ...`` runs the thrust-model calibration instead
(services.estimator.calibrate, same arguments as ``python -m services.estimator.calibrate``)."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace

from protocol.bus import LogOptions, parse_service, run_cli
from protocol.cli_args import non_negative, positive
from protocol.messages import VELOCITY_SEMANTICS
from services.estimator.service import SERVICE, EstimatorConfig, main


def parse_args(argv: list[str]) -> tuple[EstimatorConfig, LogOptions]:
    d = EstimatorConfig.__dataclass_fields__
    p = argparse.ArgumentParser(prog="python -m services.estimator",
                                description="water current estimator: NavState in, CurrentEstimate out")
    p.add_argument("--rate", type=positive, default=d["rate"].default,
                   help="publication rate [Hz] (default %(default)s)")
    p.add_argument("--tau", type=non_negative, default=d["tau"].default,
                   help="vehicle velocity time constant [s], 0 = ideal (default %(default)s)")
    p.add_argument("--q", type=positive, default=d["q"].default,
                   help="process noise density of the current [m^2/s^3] (default %(default)s)")
    p.add_argument("--r", type=positive, default=d["r"].default,
                   help="measurement noise variance [m^2/s^2] (default %(default)s)")
    p.add_argument("--max-speed", type=positive, default=d["max_speed"].default,
                   help="vehicle top speed through the water [m/s] (default %(default)s)")
    p.add_argument("--stale", type=positive, default=d["stale"].default,
                   help="estimate invalid after this long without navigation [s] (default %(default)s)")
    p.add_argument("--ndim", type=int, choices=(2, 3), default=d["ndim"].default,
                   help="the map's dimension: that of the current estimated (a plan of another "
                        "dimension overrides it) (default %(default)s)")
    p.add_argument("--semantics", choices=VELOCITY_SEMANTICS, default=d["semantics"].default,
                   help="what the vehicle's velocity setpoint is: through the water (the command then "
                        "measures the water velocity) or over ground (ArduSub GUIDED: it does not) "
                        "(default %(default)s)")
    p.add_argument("--model", default=d["model"].default, metavar="FILE",
                   help="thrust model file (default: the shipped ArduSub vectored model)")
    p.add_argument("--no-drag-fit", action="store_true",
                   help="do not refine the thrust model's drag from a DVL water track (docs/currents.md, "
                        "\"Refining the drag online\"; default: refine it)")
    p.add_argument("--dvl-sigma", type=positive, default=d["dvl_sigma"].default,
                   help="DVL water-track noise, 1-sigma per axis [m/s] (default %(default)s)")
    p.add_argument("--thrust-sigma", type=positive, default=d["thrust_sigma"].default,
                   help="thrust model error, 1-sigma per axis [m/s] (default %(default)s)")
    p.add_argument("--force-rel-sigma", type=non_negative, default=d["force_rel_sigma"].default,
                   help="the thrust model's force balance is trusted to this fraction of the force, "
                        "1-sigma: its bias, added to the reported sigma (0 = off; default %(default)s, "
                        "docs/currents.md)")
    p.add_argument("--force-sigma", type=non_negative, default=d["force_sigma"].default,
                   help="... and to this force [N] (0 = off; default: the thrust model's calibration "
                        "residual, 0.94 N for the shipped model)")
    p.add_argument("--thruster-rel-sigma", type=non_negative, default=d["thruster_rel_sigma"].default,
                   help="each thruster's thrust trusted to this fraction, 1-sigma, on every axis it "
                        "pushes along (0 = off; default %(default)s, docs/currents.md)")
    p.add_argument("--mass", type=non_negative, default=d["mass"].default,
                   help="mass [kg] of the thrust model's acceleration correction, 0 = off "
                        "(default %(default)s)")
    a = parse_service(p, SERVICE, argv)
    ns = a.ns
    cfg = EstimatorConfig(bus=a.bus, vehicle=a.vehicle, rate=ns.rate, tau=ns.tau,
                          q=ns.q, r=ns.r, max_speed=ns.max_speed, stale=ns.stale, ndim=ns.ndim,
                          semantics=ns.semantics, model=ns.model, dvl_sigma=ns.dvl_sigma,
                          thrust_sigma=ns.thrust_sigma, mass=ns.mass, force_rel_sigma=ns.force_rel_sigma,
                          force_sigma=ns.force_sigma, thruster_rel_sigma=ns.thruster_rel_sigma)
    cfg = replace(cfg, drag_fit=not ns.no_drag_fit)
    return cfg, a.log


def cli(argv: list[str] | None = None) -> int:
    """The ``uuv-estimator`` console script; ``calibrate ...`` runs services.estimator.calibrate."""
    args = sys.argv[1:] if argv is None else list(argv)
    if args[:1] == ["calibrate"]:
        from services.estimator import calibrate
        return calibrate.main(args[1:])
    return run_cli(SERVICE, parse_args, main, args)


if __name__ == "__main__":
    sys.exit(cli())
