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
import json
import math
import queue
import shutil
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from protocol import config, keys
from protocol.bus import (
    DEFAULT_CONNECT,
    BusConfig,
    configure_logging,
    stop_on_signals,
    subscribe_decoded,
    zenoh_config,
)
from protocol.codec import ENCODING, decode, encode
from protocol.errors import ProtocolError
from protocol.messages import (
    MAP_UPDATE_CHUNK,
    Cancel,
    CurrentEstimate,
    Event,
    Goal,
    Message,
    NavState,
    Plan,
    Resume,
    Setpoint,
    Status,
    split_map_update,
)

EXIT_REACHED, EXIT_NO_ANSWER, EXIT_USAGE, EXIT_NO_PATH, EXIT_FAILSAFE, EXIT_CANCELLED = 0, 1, 2, 3, 4, 5
EXIT_OVERRIDE = 6
ENDINGS = {"goal_reached": EXIT_REACHED, "no_path": EXIT_NO_PATH, "goal_rejected": EXIT_NO_PATH,
           "goal_cancelled": EXIT_CANCELLED, "override": EXIT_OVERRIDE}


class CliError(Exception):
    """A problem to report in one line (exit code ``code``)."""

    def __init__(self, message: str, code: int = EXIT_NO_ANSWER) -> None:
        super().__init__(message)
        self.code = code


# --------------------------------------------------------------------------- session
def open_bounded(ns: argparse.Namespace) -> zenoh.Session:
    """A client session that gives up after ``ns.timeout`` seconds instead of waiting forever."""
    bc = BusConfig(connect=tuple(ns.connect or (DEFAULT_CONNECT,)), credentials_file=ns.credentials)
    try:
        conf = zenoh_config(bc)
    except (OSError, ValueError) as exc:
        raise CliError(f"cannot read the credentials: {exc}", EXIT_USAGE) from exc
    conf.insert_json5("connect/timeout_ms", str(max(1, int(ns.timeout * 1000))))
    conf.insert_json5("connect/exit_on_failure", "true")
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        raise CliError(f"no Zenoh router answered at {', '.join(bc.connect)} within {ns.timeout:g} s; "
                       "start one with 'python -m deploy.router' or give --connect") from exc


def put(session: zenoh.Session, key: str, msg: Message) -> None:
    session.put(key, encode(msg), encoding=zenoh.Encoding(ENCODING),
                congestion_control=zenoh.CongestionControl.BLOCK, priority=zenoh.Priority.INTERACTIVE_HIGH)


# --------------------------------------------------------------------------- parsing
def parse_points(tokens: Sequence[str], dims: int) -> list[tuple[float, ...]]:
    """Positions from ``X,Y[,Z]`` tokens, or from a flat list of numbers taken ``dims`` at a time."""
    if any("," in t for t in tokens):
        pts = [tuple(float(c) for c in t.split(",")) for t in tokens]
    else:
        nums = [float(t) for t in tokens]
        if len(nums) % dims:
            raise CliError(f"{len(nums)} numbers do not make positions of {dims} coordinates; "
                           "give X Y pairs (or --3d for X Y Z), or X,Y tokens", EXIT_USAGE)
        pts = [tuple(nums[i:i + dims]) for i in range(0, len(nums), dims)]
    if not pts:
        raise CliError("give at least one position", EXIT_USAGE)
    return pts


def build_goal(position: Sequence[float], goal_id: str | None, speed: float | None, now: float,
               heading: float | None = None) -> Goal:
    try:
        return Goal(stamp=now, position=tuple(position), id=goal_id, speed=speed, heading=heading)
    except ProtocolError as exc:
        raise CliError(f"bad goal: {exc}", EXIT_USAGE) from exc


# --------------------------------------------------------------------------- goal
def follow(events: queue.Queue[Event], goal_id: str, deadline: float,
           echo: Callable[[str], None]) -> int:
    """Print the events about ``goal_id`` until one ends it; the exit code (module docstring)."""
    while (left := deadline - time.monotonic()) > 0:
        try:
            ev = events.get(timeout=min(left, 0.5))
        except queue.Empty:
            continue
        about_it = ev.goal_id == goal_id
        if about_it or ev.kind in ("failsafe", "autopilot"):
            echo(f"[{ev.source}] {ev.kind}: {ev.message}")
        if ev.kind == "failsafe" and ev.level == "error" and ev.goal_id in (None, goal_id):
            return EXIT_FAILSAFE  # this goal's, or the vehicle's (a lost link), not another goal's
        if about_it and ev.kind in ENDINGS:
            return ENDINGS[ev.kind]
    echo(f"goal {goal_id}: no end within the timeout")
    return EXIT_NO_ANSWER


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


# --------------------------------------------------------------------------- cancel, resume
def command_answered(ns: argparse.Namespace, key: str, msg: Message, source: str, done: str,
                     ignored: str) -> int:
    """Put ``msg`` on ``key`` and wait for ``source``'s answer: exit 0 on a ``done`` event, 3 on a
    ``warning`` starting with ``ignored`` (nothing to act on), 1 when none comes within ``--timeout``."""
    with open_bounded(ns) as s:
        events: queue.Queue[Event] = queue.Queue(maxsize=10_000)
        sub = subscribe_decoded(s, keys.event(ns.vehicle), Event, events.put_nowait)
        try:
            put(s, key, msg)
            deadline = time.monotonic() + ns.timeout
            while (left := deadline - time.monotonic()) > 0:
                try:
                    ev = events.get(timeout=min(left, 0.5))
                except queue.Empty:
                    continue
                if ev.source == source and ev.kind == done:
                    print(f"[{source}] {done}: {ev.message}")
                    return 0
                if ev.source == source and ev.kind == "warning" and ev.message.startswith(ignored):
                    print(f"[{source}] {ev.message}")
                    return EXIT_NO_PATH
        finally:
            sub.undeclare()
    print(f"uuv: the {source} did not answer within {ns.timeout:g} s", file=sys.stderr)
    return EXIT_NO_ANSWER


def cmd_cancel(ns: argparse.Namespace) -> int:
    """Exit 0 when the planner confirms (``goal_cancelled``), 3 when it says there was nothing to
    cancel, 1 when it does not answer within ``--timeout``."""
    try:
        msg = Cancel(stamp=time.time(), goal_id=ns.id, reason=ns.reason)
    except ProtocolError as exc:
        raise CliError(f"bad cancel: {exc}", EXIT_USAGE) from exc
    return command_answered(ns, keys.cancel(ns.vehicle), msg, "planner", "goal_cancelled", "cancel ")


def cmd_resume(ns: argparse.Namespace) -> int:
    """Exit 0 when the controller resumes (``resumed``: it engages the vehicle again), 3 when
    nothing was suspended, 1 when it does not answer within ``--timeout``."""
    try:
        msg = Resume(stamp=time.time(), goal_id=ns.id, reason=ns.reason)
    except ProtocolError as exc:
        raise CliError(f"bad resume: {exc}", EXIT_USAGE) from exc
    return command_answered(ns, keys.resume(ns.vehicle), msg, "controller", "resumed", "resume ")


# --------------------------------------------------------------------------- map
def read_positions(path: Path, dims: int | None) -> list[tuple[float, ...]]:
    """Positions [m] from ``path``: a ``.npy`` array of shape (N, 2|3), or text with one
    ``x,y[,z]`` (or whitespace-separated) position per line, ``#`` comments allowed."""
    import numpy as np

    try:
        if path.suffix == ".npy":
            arr = np.load(path, allow_pickle=False)
        else:
            text = path.read_text(encoding="utf-8").replace(",", " ")
            rows = [ln.split("#", 1)[0].split() for ln in text.splitlines()]
            arr = np.array([[float(c) for c in r] for r in rows if r], dtype=float)
    except (OSError, ValueError) as exc:
        raise CliError(f"cannot read positions from {path}: {exc}", EXIT_USAGE) from exc
    if arr.ndim != 2 or arr.shape[1] not in (2, 3) or (dims is not None and arr.shape[1] != dims):
        raise CliError(f"{path}: expected one position of {dims or '2 or 3'} coordinates [m] per row, "
                       f"got an array of shape {arr.shape}", EXIT_USAGE)
    return [tuple(float(c) for c in row) for row in arr]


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
            return _confirm_map(events, {str(u.id) for u in updates}, time.monotonic() + ns.wait_timeout)
        finally:
            if sub is not None:
                sub.undeclare()


def _confirm_map(events: queue.Queue[Event], ids: set[str], deadline: float) -> int:
    """Wait for the planner's answer to each MapUpdate id in ``ids``. A rejection carries no id,
    so any ``map_rejected`` while waiting counts as a refusal of this change."""
    changed, pending = 0, set(ids)
    while pending and (left := deadline - time.monotonic()) > 0:
        try:
            ev = events.get(timeout=min(left, 0.5))
        except queue.Empty:
            continue
        if ev.source != "planner":
            continue
        if ev.kind == "map_rejected":
            print(f"[planner] map_rejected: {ev.message}")
            return EXIT_NO_PATH
        if ev.kind == "map_updated" and ev.data.get("id") in pending:
            pending.discard(ev.data["id"])
            changed += int(ev.data.get("changed", 0))
    if pending:
        print(f"uuv: the planner confirmed {len(ids) - len(pending)} of {len(ids)} map update(s) in time",
              file=sys.stderr)
        return EXIT_NO_ANSWER
    print(f"[planner] map_updated: {len(ids)} update(s), {changed} cell(s) changed")
    return 0


# --------------------------------------------------------------------------- status
def gather_status(s: zenoh.Session, vehicle: str, timeout: float) -> tuple[set[str], dict[str, Status]]:
    alive = set()
    for reply in s.liveliness().get(keys.alive_all(vehicle), timeout=timeout):
        if reply.ok is not None:
            alive.add(str(reply.ok.key_expr).rsplit("/", 1)[-1])
    status: dict[str, Status] = {}
    for reply in s.get(keys.status_all(vehicle), target=zenoh.QueryTarget.ALL,
                       consolidation=zenoh.ConsolidationMode.NONE, timeout=timeout):
        if reply.ok is None:
            continue
        try:
            st = decode(Status, bytes(reply.ok.payload.to_bytes()))
        except ProtocolError:
            continue
        status[st.service] = st
    return alive, status


def status_table(alive: set[str], status: dict[str, Status]) -> list[str]:
    rows = [f"{'service':<11} {'alive':<5} {'state':<12} {'uptime':>8}  details"]
    for name in sorted(set(keys.SERVICES) | alive | set(status)):
        st = status.get(name)
        details = "" if st is None else json.dumps(_brief(st.details), separators=(",", ":"))
        rows.append(f"{name:<11} {'yes' if name in alive else 'no':<5} "
                    f"{st.state if st else '—':<12} {f'{st.uptime_s:.0f} s' if st else '—':>8}  "
                    f"{details[:120]}")
        if st is not None and isinstance(st.details.get("inputs"), dict):
            rows.append(f"{'':<11} inputs: {input_ages(st.details['inputs'])}")
    return rows


def input_ages(inputs: dict[str, Any]) -> str:
    """``nav 0.05 s ago (1203), goal never, ...``: how fresh each subscribed input of a
    service is (its Status ``details["inputs"]``, protocol.bus)."""
    parts = []
    for tag, d in sorted(inputs.items()):
        if not isinstance(d, dict):
            continue
        age, n = d.get("age_s"), d.get("samples", 0)
        parts.append(f"{tag} never" if not isinstance(age, (int, float))
                     else f"{tag} {age:.2f} s ago ({n})")
    return ", ".join(parts) or "none"


def _brief(d: dict[str, Any]) -> dict[str, Any]:
    """Scalars only, for one table row."""
    return {k: round(v, 3) if isinstance(v, float) else v for k, v in d.items()
            if isinstance(v, (str, int, float, bool)) or v is None}


def cmd_status(ns: argparse.Namespace) -> int:
    with open_bounded(ns) as s:
        alive, status = gather_status(s, ns.vehicle, ns.timeout)
    for row in status_table(alive, status):
        print(row)
    return 0 if alive else EXIT_NO_ANSWER


# --------------------------------------------------------------------------- watch
@dataclass
class View:
    """What ``uuv watch`` shows: the latest of each message, the last events."""

    nav: NavState | None = None
    current: CurrentEstimate | None = None
    setpoint: Setpoint | None = None
    plan: Plan | None = None
    events: list[Event] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)
    n_events: int = 0  # events added in all
    n_shown: int = 0  # of them, shown by :meth:`plain`

    def add_event(self, ev: Event) -> None:
        with self.lock:
            self.events = [*self.events[-7:], ev]
            self.n_events += 1

    def lines(self, vehicle: str, now: float) -> list[str]:
        with self.lock:
            evs = list(self.events)
        return self._lines(vehicle, now, evs)

    def plain(self, vehicle: str, now: float) -> list[str]:
        """The view for a pipe: each event that came since the last call on a line of its own
        (once), then one line with everything else :meth:`lines` shows."""
        with self.lock:
            new = min(self.n_events - self.n_shown, len(self.events))
            self.n_shown = self.n_events
            evs = self.events[len(self.events) - new:]
        state = self._lines(vehicle, now, [])[1:-1]  # no header, no "events"
        return [f"{_clock(e.stamp)} event {e.level} [{e.source}] {e.kind}: {e.message}" for e in evs] + [
            f"{_clock(now)} " + " | ".join(" ".join(line.split()) for line in state)]

    def _lines(self, vehicle: str, now: float, evs: list[Event]) -> list[str]:
        with self.lock:
            nav, cur, sp, pl = self.nav, self.current, self.setpoint, self.plan
        out = [f"uuv watch — vehicle {vehicle} — {_clock(now)}"]
        if nav is None:
            out.append("vehicle      no navigation yet")
        else:
            age = now - nav.stamp
            out.append(f"vehicle      {nav.mode:<10} {'ARMED' if nav.armed else 'disarmed':<9} "
                       f"link {'ok' if nav.link_ok else 'LOST'}   ({age:.1f} s ago)")
            out.append(f"position     {_vec(nav.position)} m   velocity {_vec(nav.velocity)} m/s")
        if pl is not None:
            out.append(f"plan         goal {pl.goal_id} seq {pl.seq} ({pl.reason}), "
                       f"{len(pl.waypoints)} waypoints, {pl.length:.1f} m")
        if sp is not None:
            out.append(f"to go        {sp.distance_to_go:7.2f} m   cross-track {sp.cross_track:5.2f} m"
                       f"{'   SATURATED' if sp.saturated else ''}"
                       f"{'' if sp.feasible else '   INFEASIBLE (current too strong)'}")
            out.append(f"setpoint     v_d {_vec(sp.v_desired)}  v_cur {_vec(sp.v_current)}  "
                       f"v_plan {_vec(sp.v_plan)} m/s")
            out.append(f"sent         {_vec(sp.v_sent)} m/s ({sp.semantics.replace('_', ' ')})")
        if cur is not None:
            out.append(f"current      {_vec(cur.velocity)} m/s ± {_vec(cur.sigma)} "
                       f"{'' if cur.valid else '(not valid yet)'}")
        out.append("events")
        for ev in evs:
            out.append(f"  {_clock(ev.stamp)} {ev.level:<7} [{ev.source}] {ev.kind}: {ev.message}")
        return out


def _clock(stamp: float) -> str:
    return time.strftime("%H:%M:%S", time.localtime(stamp))


def _vec(v: Sequence[float]) -> str:
    return "(" + ", ".join(f"{x:+.2f}" for x in v) + ")"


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


# --------------------------------------------------------------------------- record / replay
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


# --------------------------------------------------------------------------- main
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
