"""The whole stack on one machine: router, planner, estimator, controller and simulator.

    python -m deploy.launch [--scenario FILE] [--config VEHICLE.toml] [--connect ENDPOINT]
                            [--exit-on-arrival] [--sitl sim|ardusub] [--ardusub PATH]
                            [--physics sitl|json] [--gcs URL ...]

Starts them as child processes, sends the scenario's goal, prints every goal's summary
(:mod:`deploy.goal_summary`) and stops every child on SIGINT/SIGTERM. This module holds the options
and the start; the command lines are :mod:`deploy.launch_children`'s, the credentials
:mod:`deploy.launch_secrets`', the waits and the supervision :mod:`deploy.launch_supervise`'s.
What it does step by step: docs/operating.md, "The launcher"; with ``--sitl ardusub``: docs/ardusub.md.
"""

from __future__ import annotations

import argparse
import math
import socket
import sys
import tempfile
from pathlib import Path

from deploy.launch_children import (
    ROOT,
    ArdusubRun,
    child_commands,
    child_cwd,
    forecast_command,
    pilot_port,
    record_command,
    scenario_dvl_port,
    tlog_beside,
    velocity_semantics,
)
from deploy.launch_secrets import check_secrets, child_env, credentials_file, write_fleet_router_file
from deploy.launch_supervise import supervise, wait_for_services
from deploy.procs import Child, set_realtime, spawn, stop_children
from protocol import config, keys
from protocol.bus import BusConfig, configure_logging, open_session
from protocol.cli_args import integer, non_negative, number, positive
from protocol.net import free_port, port_free
from protocol.scenario import ScenarioError, load_scenario, sim_depth
from protocol.signals import stop_on_signals
from sitl import ArdusubError
from sitl.process import free_instance
from sitl.setup import ARDUSUB_ENV, PHYSICS, prepare, resolve_binary
from sitl.wind import wind_params

DEFAULT_SCENARIO = ROOT / "scenarios" / "demo.toml"


def parse_ekf_origin(text: str | None) -> tuple[float, ...] | None:
    """``LAT,LON[,ALT]`` [deg, deg, m] (None for None); ValueError in one line."""
    if text is None:
        return None
    v = tuple(float(x) for x in text.split(","))
    if (len(v) not in (2, 3) or not all(math.isfinite(x) for x in v)
            or not (-90 <= v[0] <= 90 and -180 <= v[1] <= 180)):
        raise ValueError(f"must be LAT,LON[,ALT] in degrees (and metres), got {text!r}")
    return v


#: the children that play the vehicle, and the controller: ``--realtime`` gives them a real-time priority
REALTIME_CHILDREN = ("sim", "ardusub", "controller")


def parser() -> argparse.ArgumentParser:
    """The launcher's options (the vehicle file's ``[launch]`` values are read over them)."""
    p = argparse.ArgumentParser(prog="python -m deploy.launch", description=__doc__.split("\n")[0])
    p.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    p.add_argument("--config", type=Path, default=None, metavar="FILE",
                   help="vehicle configuration file (deploy/vehicle.toml), passed to every service")
    p.add_argument("--connect", metavar="ENDPOINT", help="use this router instead of starting one")
    p.add_argument("--port", type=int, default=7447, help="router port on 127.0.0.1 (0 = any free)")
    p.add_argument("--mavlink-port", type=int, default=0, help="UDP port of the vehicle link (0 = free)")
    p.add_argument("--vehicle", default=keys.DEFAULT_VEHICLE)
    p.add_argument("--exit-on-arrival", action="store_true", help="stop everything after the summary")
    p.add_argument("--timeout", type=non_negative, default=0.0, help="give up after S seconds (0 = never)")
    p.add_argument("--log-dir", type=Path, default=None)
    p.add_argument("--secrets", type=Path, default=None, metavar="DIR",
                   help="secure stack: authenticating router with access control, signed MAVLink; "
                        "DIR from python -m deploy.make_secrets (the launcher uses the operator account)")
    p.add_argument("--record", type=Path, default=None, metavar="FILE.mcap",
                   help="record every key of the vehicle to this MCAP file (uuv record), and the "
                        "controller's MAVLink link beside it as FILE.tlog")
    p.add_argument("--forecast", action="store_true",
                   help="publish the scenario's own current as the forecast (a CurrentField on its map, "
                        "every 10 s; python -m deploy.current_field): time / energy goals are planned in it")
    p.add_argument("--current-sigma", type=positive, default=0.05,
                   help="send the goal once the current estimate's sigma is below this [m/s]")
    p.add_argument("--sitl", choices=("sim", "ardusub"), default="sim",
                   help="the vehicle: the project's simulator (python -m sim, default) or the ArduSub "
                        "SITL firmware")
    p.add_argument("--ardusub", type=Path, default=None, metavar="PATH",
                   help=f"ArduSub SITL binary for --sitl ardusub (default ${ARDUSUB_ENV})")
    p.add_argument("--speedup", type=number(0.1, 100.0, "x"), default=1.0,
                   help="ArduSub SITL --speedup (1 = real time)")
    p.add_argument("--physics", choices=PHYSICS, default="sitl",
                   help="with --sitl ardusub: SITL's own submarine physics (sitl, default; the current as "
                        "SIM_WIND) or the project's (json: python -m sim.json_physics over ArduPilot's "
                        "JSON backend, any current model); docs/ardusub.md")
    p.add_argument("--no-gps", action="store_true",
                   help="with --sitl ardusub --physics json: GPS off, ArduSub's EKF3 on the simulated DVL "
                        "A50 through the DVL client (services.dvl --mavlink on SERIAL1); docs/dvl.md")
    p.add_argument("--ekf-origin", default=None, metavar="LAT,LON[,ALT]",
                   help="with --no-gps: the EKF origin the controller sets (default the SITL's home, "
                        "the scenario's [sim] origin)")
    p.add_argument("--realtime", type=integer(1, 99), default=None, metavar="PRIO",
                   help="run the simulated vehicle (the simulator, or ArduSub SITL and its JSON physics) "
                        "and the controller at the real-time priority PRIO (SCHED_FIFO, 1-99; needs root or "
                        "CAP_SYS_NICE), so a busy machine does not make them late (docs/ardusub.md, \"The "
                        "physics backend\"; docs/performance.md, \"Starved CPU\")")
    p.add_argument("--gcs", action="append", default=None, metavar="URL",
                   help="a ground station's MAVLink endpoint on the simulator (passed to python -m sim "
                        "--gcs), e.g. udpin:127.0.0.1:14551; repeatable. Not with --sitl ardusub, "
                        "whose ground-station port (SERIAL2) is printed at start")
    return p


def main(argv: list[str] | None = None) -> int:
    p = parser()
    ns = config.parse(p, "launch", sys.argv[1:] if argv is None else argv)
    configure_logging("launch", "WARNING")
    if ns.config is not None:
        vc = config.load(ns.config)  # checked by config.parse already
        if ns.secrets is not None and vc.get("zenoh", "credentials") is not None:
            print(f"launch: {ns.config}: [zenoh] credentials: --secrets gives every process its own "
                  "credentials; remove the key or drop --secrets", file=sys.stderr)
            return 2
    try:
        sc = load_scenario(ns.scenario)
        sc.occupancy()
    except (ScenarioError, ValueError) as exc:
        print(f"launch: {exc}", file=sys.stderr)
        return 2
    run: ArdusubRun | None = None
    if ns.physics != "sitl" and ns.sitl != "ardusub":
        print("launch: --physics is the ArduSub SITL's (--sitl ardusub); the project's simulator has its own",
              file=sys.stderr)
        return 2
    if ns.sitl == "ardusub":
        try:
            binary = resolve_binary(ns.ardusub)
            if ns.secrets is not None:
                raise ArdusubError("--secrets is not supported with --sitl ardusub (the SITL's "
                                        "MAVLink signing is not set up by the launcher)")
            if ns.gcs:
                raise ArdusubError("--gcs is for the simulator; with --sitl ardusub a ground station "
                                        "connects to the SITL's SERIAL2 TCP port (printed at start)")
            if ns.no_gps and ns.physics != "json":
                raise ArdusubError("--no-gps needs --physics json (the simulated DVL A50 is the project's "
                                   "physics')")
            if ns.physics == "sitl":
                wind_params(sc.current.model, sc.current.speed, sc.current.direction_deg,
                            sc.current.elevation_deg, sc.ndim)
        except ArdusubError as exc:
            print(f"launch: {exc}", file=sys.stderr)
            return 2
    if (ns.no_gps or ns.ekf_origin is not None) and ns.sitl != "ardusub":
        print("launch: --no-gps / --ekf-origin are for --sitl ardusub --physics json", file=sys.stderr)
        return 2
    try:
        ekf_origin = parse_ekf_origin(ns.ekf_origin)
    except ValueError as exc:
        print(f"launch: --ekf-origin: {exc}", file=sys.stderr)
        return 2
    vehicle = keys.check_vehicle(ns.vehicle)
    if ns.secrets is not None:
        try:
            check_secrets(ns.secrets, vehicle)
        except ValueError as exc:
            print(f"launch: {exc}", file=sys.stderr)
            return 2
    listen = None
    if ns.connect:
        endpoint = ns.connect
    else:
        port = ns.port or free_port()
        endpoint = listen = f"tcp/127.0.0.1:{port}"
        if not port_free(port):  # another launch's router: its vehicle must not get this launch's goals
            print(f"launch: {endpoint} is in use (another router, or another launch, is running): stop it, "
                  "or give --port 0 (any free port), or --connect it", file=sys.stderr)
            return 2
    log_dir = ns.log_dir or Path(tempfile.mkdtemp(prefix="uuv-launch-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    if ns.sitl == "ardusub":
        try:
            start = tuple(sc.start)
            setup = prepare(sc.raw, sc.path.parent if sc.path else None,
                            Path(tempfile.mkdtemp(prefix="ardusub-", dir=log_dir)),
                            instance=free_instance(), name=sc.name, physics=ns.physics, no_gps=ns.no_gps)
            sc = load_scenario(setup.scenario)
        except (ArdusubError, ScenarioError, OSError) as exc:
            print(f"launch: {exc}", file=sys.stderr)
            return 2
        dvl_port = scenario_dvl_port(sc)
        if ns.no_gps and dvl_port is None:
            dvl_port = free_port()
        run = ArdusubRun(binary=binary, setup=setup, speedup=ns.speedup, start=start,
                         dvl_port=dvl_port if ns.physics == "json" else None,
                         ekf_origin=(ekf_origin or setup.home) if ns.no_gps else ekf_origin)
    stop = stop_on_signals()
    children: list[Child] = []
    rc = 0
    print(f"launch: scenario {sc.name} ({sc.ndim}D, current {sc.current.model} "
          f"{sc.current.speed:g} m/s, compensation {'on' if sc.compensation else 'off'}, "
          f"velocity semantics {velocity_semantics(sc, run)}); "
          f"router {endpoint}; logs in {log_dir}", flush=True)
    if run is not None:
        print(f"launch: vehicle ArduSub SITL {run.binary} (instance {run.setup.instance}, physics "
              f"{run.setup.physics}, SITL folder "
              f"{run.setup.work_dir}); map shifted so that the start is local (0, 0): {run.setup.scenario}; "
              "the controller sends feasible over-ground velocities (ArduSub's loop absorbs the current)"
              + (f"; 2D: the vehicle flies at [sim] depth {sim_depth(sc):g} m (it boots at the surface)"
                 if sc.ndim == 2 else ""), flush=True)
        print(f"launch: pilot: a ground station (system 255) connects to "
              f"tcp:127.0.0.1:{pilot_port(run.setup)} (SITL SERIAL2)", flush=True)
    for url in ns.gcs or ():
        print(f"launch: pilot: the simulator listens for a ground station on {url}", flush=True)
    vehicle_config = ns.config.resolve() if ns.config is not None else None
    cmds = child_commands(sc, endpoint=endpoint, vehicle=vehicle,
                          mavlink_port=ns.mavlink_port or free_port(socket.SOCK_DGRAM),
                          listen=listen, state_dir=log_dir, secrets=ns.secrets, ardusub=run,
                          vehicle_config=vehicle_config,
                          tlog=tlog_beside(ns.record), gcs=tuple(ns.gcs or ()))
    if ns.secrets is not None and listen:
        write_fleet_router_file(ns.secrets, log_dir)
    if ns.record is not None:  # right after the router, so it records from the first message on
        assert sc.path is not None
        rec = record_command(ns.record, endpoint=endpoint, vehicle=vehicle, vehicle_config=vehicle_config,
                             scenario=run.setup.scenario if run is not None else sc.path)
        cmds.insert(1 if listen else 0, rec)
    if ns.forecast:
        assert sc.path is not None
        cmds.append(forecast_command(run.setup.scenario if run is not None else sc.path, endpoint=endpoint,
                                     vehicle=vehicle, vehicle_config=vehicle_config))
    def start_child(name: str, cmd: list[str]) -> bool:
        if name == "ardusub" and run is not None:  # in its folder, once its ports listen
            try:
                sitl = run.process(cmd, log_dir / f"{name}.log").start()
            except ArdusubError as exc:
                print(f"launch: {exc}", file=sys.stderr, flush=True)
                return False
            assert sitl.proc is not None and sitl.log is not None
            children.append(Child(name, sitl.proc, sitl.log))
        else:
            children.append(spawn(name, cmd, log_dir / f"{name}.log", cwd=child_cwd(name, run),
                                  env=child_env(name, ns.secrets, vehicle)))
        print(f"launch: started {name} (pid {children[-1].proc.pid})", flush=True)
        if ns.realtime is not None and name in REALTIME_CHILDREN:
            try:
                set_realtime(children[-1].proc.pid, ns.realtime)
            except (PermissionError, ValueError) as exc:
                print(f"launch: --realtime {ns.realtime}: {name}: {exc} (needs root or CAP_SYS_NICE)",
                      file=sys.stderr, flush=True)
                return False
            print(f"launch: {name} runs at real-time priority {ns.realtime} (SCHED_FIFO)", flush=True)
        return True

    # the simulated vehicle drifts with the current until the controller engages it: it starts once
    # the services are up (the planner's first start compiles its kernels for seconds)
    # and so does the forecast publisher (its first field then reaches a planner that listens)
    later = [(n, c) for n, c in cmds if n in ("sim", "forecast") and run is None]
    try:
        for name, cmd in cmds:
            if (name, cmd) not in later and not start_child(name, cmd):
                return 1
        operator = credentials_file(ns.secrets, vehicle, "operator") if ns.secrets else None
        with open_session(BusConfig(connect=(endpoint,), credentials_file=operator)) as session:
            if later:
                print("launch: the simulated vehicle starts once the planner, estimator and controller "
                      "are up", flush=True)
                up = wait_for_services(session, vehicle, children, stop, ns.timeout)
                if up is not True:
                    return up
                for name, cmd in later:
                    if not start_child(name, cmd):
                        return 1
            rc = supervise(session, sc, vehicle, children, stop, ns, hold_first=True,
                           match_current=run is not None, current_origin=run.start if run else ())
    finally:
        stop_children(children)
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
