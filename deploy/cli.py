"""``uuv``: the operator's command-line tool (also ``python -m deploy.cli``).

    uuv goal X Y [Z] [--speed S] [--heading DEG] [--wait]  send a goal; --wait follows it to its end
    uuv cancel [--id GOAL]                             stop pursuing the current goal (the vehicle holds)
    uuv resume [--id GOAL]                             continue a goal suspended by an override
    uuv map add|remove X,Y[,Z] ... [--file F] [--wait]  add or remove obstacles (positions [m]), any number
    uuv status                                         every service's Status and presence, one table
    uuv watch                                          a live view of the vehicle (plain lines when piped)
    uuv record FILE.mcap [--duration S]                record every key of the vehicle to MCAP
    uuv replay FILE.mcap [--speed X]                   put a recording back on the bus
    uuv plot FILE.mcap -o mission.png [--scenario F]   a picture of a recorded mission (needs .[plot])
    uuv foxglove [--port 8765] [--scenario F]          live view in Foxglove (needs .[foxglove])

Every subcommand takes ``--vehicle``, ``--connect`` and ``--credentials`` (docs/ICD.md), or reads
them from ``--config FILE`` (the vehicle file, ``deploy/vehicle.toml``; options win), and fails
with one line when no router answers within ``--timeout`` seconds. Exit codes of ``goal --wait``:
0 reached, 3 no path or rejected, 4 failsafe (an ``error``-level failsafe event while the goal was
active), 5 cancelled or replaced by another goal, 6 override (someone else took the vehicle: the
goal is suspended, ``uuv resume`` continues it), 1 no answer in time.
"""

from __future__ import annotations

import argparse
import math
import queue
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from deploy.cli_bus import command_answered, confirm_map, follow, gather_status, open_bounded, put
from deploy.cli_text import (
    EXIT_NO_ANSWER,
    EXIT_REACHED,
    EXIT_USAGE,
    CliError,
    View,
    build_goal,
    parse_points,
    read_positions,
    status_table,
)
from protocol import config, keys
from protocol.bus import DEFAULT_CONNECT, configure_logging, subscribe_decoded
from protocol.errors import ProtocolError
from protocol.messages import (
    MAP_UPDATE_CHUNK,
    Cancel,
    CurrentEstimate,
    Event,
    NavState,
    Plan,
    Resume,
    Setpoint,
    split_map_update,
)
from protocol.signals import stop_on_signals


def cmd_goal(ns: argparse.Namespace) -> int:
    goal = build_goal(ns.position, ns.id or f"cli-{int(time.time() * 1000) % 10**9}", ns.speed, time.time(),
                      ns.heading)
    with open_bounded(ns) as s:
        events: queue.Queue[Event] = queue.Queue(maxsize=10_000)
        sub = subscribe_decoded(s, keys.event(ns.vehicle), Event, events.put_nowait) if ns.wait else None
        put(s, keys.goal(ns.vehicle), goal)
        print(f"goal {goal.id} at {list(goal.position)} m sent to {ns.vehicle}")
        if sub is None:
            return EXIT_REACHED
        try:
            return follow(events, str(goal.id), time.monotonic() + ns.wait_timeout, print)
        finally:
            sub.undeclare()


def goal_command(ns: argparse.Namespace, cls: type[Cancel | Resume], key: str, source: str, done: str) -> int:
    """``uuv cancel`` / ``uuv resume``: ``cls`` of ``--id`` and ``--reason`` on ``key``, answered by
    ``source`` (:func:`deploy.cli_bus.command_answered`); a bad message is a usage error."""
    word = cls.__name__.lower()
    try:
        msg = cls(stamp=time.time(), goal_id=ns.id, reason=ns.reason)
    except ProtocolError as exc:
        raise CliError(f"bad {word}: {exc}", EXIT_USAGE) from exc
    return command_answered(ns, key, msg, source, done, f"{word} ")


def cmd_cancel(ns: argparse.Namespace) -> int:
    """Exit 0 when the planner confirms (``goal_cancelled``), 3 when it says there was nothing to
    cancel, 1 when it does not answer within ``--timeout``."""
    return goal_command(ns, Cancel, keys.cancel(ns.vehicle), "planner", "goal_cancelled")


def cmd_resume(ns: argparse.Namespace) -> int:
    """Exit 0 when the controller resumes (``resumed``: it engages the vehicle again), 3 when
    nothing was suspended, 1 when it does not answer within ``--timeout``."""
    return goal_command(ns, Resume, keys.resume(ns.vehicle), "controller", "resumed")


def cmd_map(ns: argparse.Namespace) -> int:
    """Send the change as MapUpdates of at most ``--chunk`` positions (any size fits the planner's
    input limit); with ``--wait``, exit 0 once the planner confirmed every one (``map_updated``), 3
    when it refused one (``map_rejected``), 1 when it did not answer within ``--wait-timeout``."""
    pts = parse_points(ns.points, 3 if ns.three_d else 2) if ns.points else []
    if ns.file is not None:
        pts += read_positions(Path(ns.file), len(pts[0]) if pts else (3 if ns.three_d else None))
    if not pts:
        raise CliError("give positions (X,Y tokens) or --file FILE", EXIT_USAGE)
    change_id = ns.id or f"cli-map-{int(time.time() * 1000) % 10**9}"
    try:
        updates = split_map_update(stamp=time.time(), id=change_id, chunk=ns.chunk, **{ns.action: pts})
    except ProtocolError as exc:
        raise CliError(f"bad map update: {exc}", EXIT_USAGE) from exc
    with open_bounded(ns) as s:
        events: queue.Queue[Event] = queue.Queue(maxsize=10_000)
        sub = subscribe_decoded(s, keys.event(ns.vehicle), Event, events.put_nowait) if ns.wait else None
        try:
            for upd in updates:
                put(s, keys.map_update(ns.vehicle), upd)
            print(f"map update {change_id} sent: {ns.action} {len(pts)} position(s) in {len(updates)} "
                  "update(s)")
            if sub is None:
                return 0
            return confirm_map(events, {str(u.id) for u in updates}, time.monotonic() + ns.wait_timeout)
        finally:
            if sub is not None:
                sub.undeclare()


def cmd_status(ns: argparse.Namespace) -> int:
    with open_bounded(ns) as s:
        alive, status = gather_status(s, ns.vehicle, ns.timeout)
    for row in status_table(alive, status):
        print(row)
    return 0 if alive else EXIT_NO_ANSWER


def cmd_watch(ns: argparse.Namespace) -> int:
    view = View()
    tty = sys.stdout.isatty() and not ns.plain

    def setter(name: str) -> Callable[[Any], None]:
        def f(m: Any) -> None:
            with view.lock:
                setattr(view, name, m)
        return f

    with open_bounded(ns) as s:
        subs = [subscribe_decoded(s, keys.nav(ns.vehicle), NavState, setter("nav")),
                subscribe_decoded(s, keys.current(ns.vehicle), CurrentEstimate, setter("current")),
                subscribe_decoded(s, keys.setpoint(ns.vehicle), Setpoint, setter("setpoint")),
                subscribe_decoded(s, keys.plan(ns.vehicle), Plan, setter("plan")),
                subscribe_decoded(s, keys.event(ns.vehicle), Event, view.add_event)]
        end = time.monotonic() + ns.duration if ns.duration else math.inf
        try:
            while time.monotonic() < end:
                if tty:
                    lines = view.lines(ns.vehicle, time.time())
                    width = shutil.get_terminal_size().columns
                    sys.stdout.write("\x1b[H\x1b[2J" + "\n".join(line[:width] for line in lines) + "\n")
                else:
                    sys.stdout.write("\n".join(view.plain(ns.vehicle, time.time())) + "\n")
                sys.stdout.flush()
                time.sleep(min(ns.period, max(0.0, end - time.monotonic())))
        except KeyboardInterrupt:
            pass
        finally:
            for sub in subs:
                sub.undeclare()
    return 0


def cmd_record(ns: argparse.Namespace) -> int:
    from deploy.record import record

    stop = stop_on_signals()
    with open_bounded(ns) as s:
        stats = record(s, ns.vehicle, Path(ns.file), stop, duration=ns.duration,
                       scenario=_scenario(ns.scenario),
                       on_start=lambda: print(f"recording uuv/{ns.vehicle}/** to {ns.file} (Ctrl-C to stop)",
                                              file=sys.stderr, flush=True))
    print(f"{stats.written} messages written to {ns.file} ({stats.undecodable} undecodable, "
          f"{stats.dropped} dropped)")
    return 0


def cmd_replay(ns: argparse.Namespace) -> int:
    from deploy.record import replay

    path = Path(ns.file)
    if not path.is_file():
        raise CliError(f"no recording at {path}", EXIT_USAGE)
    stop = stop_on_signals()
    with open_bounded(ns) as s:
        n = replay(s, path, stop, speed=ns.speed, vehicle=ns.as_vehicle)
    print(f"{n} messages replayed from {path}")
    return 0


def cmd_plot(ns: argparse.Namespace) -> int:
    path = Path(ns.file)
    if not path.is_file():
        raise CliError(f"no recording at {path}", EXIT_USAGE)
    try:
        import matplotlib  # noqa: F401
    except ImportError as exc:
        raise CliError("uuv plot needs matplotlib: pip install 'uuv-cbnnp[plot]'", EXIT_USAGE) from exc
    from deploy.plot import load_mission, plot_mission

    scenario = _scenario(ns.scenario)
    out = Path(ns.output)
    summary = plot_mission(load_mission(path), out, scenario=scenario, title=ns.title or path.stem)
    print(f"wrote {out}: " + ", ".join(f"{k} {v:.3f}" for k, v in summary.items()))
    return 0


def cmd_foxglove(ns: argparse.Namespace) -> int:
    try:
        import foxglove  # noqa: F401
    except ImportError as exc:
        raise CliError("uuv foxglove needs foxglove-sdk: pip install 'uuv-cbnnp[foxglove]'",
                       EXIT_USAGE) from exc
    from deploy.foxglove_live import serve

    scenario = _scenario(ns.scenario)
    stop = stop_on_signals()
    with open_bounded(ns) as s:
        n = serve(s, ns.vehicle, stop, host=ns.host, port=ns.port, scenario=scenario,
                  on_start=lambda port: print(f"foxglove: serving {ns.vehicle} on ws://{ns.host}:{port}",
                                              file=sys.stderr, flush=True))
    print(f"{n} messages served")
    return 0


def _scenario(path: str | None) -> Any:
    from protocol.scenario import ScenarioError, load_scenario

    try:
        return load_scenario(path) if path else None
    except ScenarioError as exc:
        raise CliError(str(exc), EXIT_USAGE) from exc


def parser() -> argparse.ArgumentParser:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--vehicle", default=keys.DEFAULT_VEHICLE, help="vehicle id (default %(default)s)")
    common.add_argument("-e", "--connect", action="append", metavar="ENDPOINT",
                        help=f"router endpoint (default {DEFAULT_CONNECT}); repeatable")
    common.add_argument("--credentials", metavar="FILE", help="'user:password' file for a secured router")
    common.add_argument("--timeout", type=float, default=3.0, help="seconds to wait for the router [s]")
    config.add_arguments(common, log_level="WARNING")
    p = argparse.ArgumentParser(prog="uuv", description="Operate a UUV running the CBNNP autonomy stack.")
    sub = p.add_subparsers(dest="command", required=True)
    g = sub.add_parser("goal", parents=[common], help="send a goal")
    g.add_argument("position", type=float, nargs="+", metavar="X Y [Z]", help="goal position [m], local NED")
    g.add_argument("--id", help="goal id (default: generated)")
    g.add_argument("--speed", type=float, help="desired speed over ground [m/s]")
    g.add_argument("--heading", type=float,
                   help="heading to hold on the way and at the goal [deg from north]")
    g.add_argument("--wait", action="store_true", help="follow the goal's events to its end")
    g.add_argument("--wait-timeout", type=float, default=600.0, help="give up waiting after [s]")
    g.set_defaults(run=cmd_goal)
    c = sub.add_parser("cancel", parents=[common], help="stop pursuing the current goal")
    c.add_argument("--id", help="cancel only if this is the current goal")
    c.add_argument("--reason", help="said in the goal_cancelled event")
    c.set_defaults(run=cmd_cancel)
    rs = sub.add_parser("resume", parents=[common],
                        help="continue the goal suspended when someone else took the vehicle")
    rs.add_argument("--id", help="resume only if this is the suspended goal")
    rs.add_argument("--reason", help="said in the resumed event")
    rs.set_defaults(run=cmd_resume)
    m = sub.add_parser("map", parents=[common], help="add or remove obstacles")
    m.add_argument("action", choices=("add", "remove"))
    m.add_argument("points", nargs="*", metavar="X,Y[,Z]", help="positions [m]: X,Y tokens or X Y pairs")
    m.add_argument("--3d", dest="three_d", action="store_true", help="flat numbers are X Y Z triples")
    m.add_argument("--file", metavar="FILE",
                   help="more positions: .npy (N x 2|3) or text, one x,y[,z] a line")
    m.add_argument("--id", help="id of the change (its updates are ID#k/n; default: generated)")
    m.add_argument("--chunk", type=int, default=MAP_UPDATE_CHUNK,
                   help="positions per MapUpdate (default %(default)s: well inside the 1 MiB input limit)")
    m.add_argument("--wait", action="store_true", help="wait until the planner confirmed every update")
    m.add_argument("--wait-timeout", type=float, default=60.0, help="give up waiting after [s]")
    m.set_defaults(run=cmd_map)
    st = sub.add_parser("status", parents=[common], help="every service's status and presence")
    st.set_defaults(run=cmd_status)
    w = sub.add_parser("watch", parents=[common], help="a live view of the vehicle")
    w.add_argument("--period", type=float, default=0.5, help="refresh period [s]")
    w.add_argument("--duration", type=float, default=0.0, help="stop after [s] (default: until Ctrl-C)")
    w.add_argument("--plain", action="store_true", help="plain lines even on a terminal")
    w.set_defaults(run=cmd_watch)
    r = sub.add_parser("record", parents=[common], help="record the vehicle's keys to an MCAP file")
    r.add_argument("file", metavar="FILE.mcap")
    r.add_argument("--duration", type=float, default=0.0, help="stop after [s] (default: until Ctrl-C)")
    r.add_argument("--scenario", help="scenario file whose map to record (as a foxglove.Grid)")
    r.set_defaults(run=cmd_record)
    rp = sub.add_parser("replay", parents=[common], help="put an MCAP recording back on the bus")
    rp.add_argument("file", metavar="FILE.mcap")
    rp.add_argument("--speed", type=float, default=1.0, help="time scale (2 = twice as fast)")
    rp.add_argument("--as-vehicle", help="replay under this vehicle id instead of the recorded one")
    rp.set_defaults(run=cmd_replay)
    pl = argparse.ArgumentParser(add_help=False)
    config.add_arguments(pl, log_level="WARNING")  # plot reads nothing of the file, but takes it too
    pp = sub.add_parser("plot", parents=[pl], help="a picture of a recorded mission")
    pp.add_argument("file", metavar="FILE.mcap")
    pp.add_argument("-o", "--output", default="mission.png", metavar="PNG")
    pp.add_argument("--scenario", help="scenario file whose map to draw under the tracks")
    pp.add_argument("--title")
    pp.set_defaults(run=cmd_plot, vehicle=keys.DEFAULT_VEHICLE)
    fx = sub.add_parser("foxglove", parents=[common], help="serve a live view to Foxglove")
    fx.add_argument("--host", default="127.0.0.1", help="address to serve on (default %(default)s)")
    fx.add_argument("--port", type=int, default=8765, help="WebSocket port (0 = any free)")
    fx.add_argument("--scenario", help="scenario file whose map to show")
    fx.set_defaults(run=cmd_foxglove)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    ns = config.parse(parser(), "cli", sys.argv[1:] if argv is None else list(argv))
    configure_logging("uuv", getattr(ns, "log_level", "WARNING"), json=bool(getattr(ns, "log_json", False)),
                      vehicle=ns.vehicle)
    try:
        keys.check_vehicle(ns.vehicle)
        if ns.command == "goal" and len(ns.position) not in (2, 3):
            raise CliError("a goal has 2 or 3 coordinates: uuv goal X Y [Z]", EXIT_USAGE)
        return int(ns.run(ns))
    except ProtocolError as exc:
        print(f"uuv: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except CliError as exc:
        print(f"uuv: {exc}", file=sys.stderr)
        return exc.code
    except ValueError as exc:
        print(f"uuv: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
