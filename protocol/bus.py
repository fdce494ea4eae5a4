"""The Zenoh side of every process: configuration, publishing, inbox, status, presence.

Services are thin adapters: a Zenoh callback only copies the payload into a
bounded inbox; the service's own loop decodes (``protocol.codec``) and acts. Nothing here
knows about planning or control.

Zenoh runs callbacks on its own threads (an exception there is only logged), so no service
code runs there: subscribers and liveliness subscribers hand samples to :attr:`Bus.inbox`,
and status queries wait in a ring channel (the zenoh-python channel handler, no callback)
until the service loop answers them in :meth:`Bus.get`, :meth:`Bus.drain` or
:meth:`Bus.serve` with its ``status()`` function, on its own thread. Every status reply also
says how fresh each subscribed input is (``details["inputs"]``: samples received and the age of
the latest, per subscription), so an operator sees which topic went quiet, not only that a
service is alive.

Tools that only watch (the CLI, the launcher, the test harness) use :func:`subscribe_decoded` and
:func:`subscribe_presence`, whose callbacks decode a sample and hand it on under the caller's lock.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import queue
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, TypeVar

import zenoh

from protocol import config, keys
from protocol.codec import ENCODING, decode, encode
from protocol.errors import ProtocolError
from protocol.logs import LogOptions
from protocol.logs import configure_logging as configure_logging  # where every process finds it
from protocol.messages import Event, Message, Status
from protocol.signals import stop_on_signals

log = logging.getLogger(__name__)
M = TypeVar("M", bound=Message)

DEFAULT_CONNECT = "tcp/127.0.0.1:7447"
RETRY = {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}
CREDENTIALS_ENV = ("UUV_ZENOH_USER", "UUV_ZENOH_PASSWORD")
CREDENTIALS_FILE_ENV = "UUV_ZENOH_CREDENTIALS"

_ENCODING = zenoh.Encoding(ENCODING)
QUERY_RING = 32  # status queries waiting for the service loop
NO_ROUTER_WARNING_S = 5.0  # [s] waiting for the router this long: one warning (and keep waiting)


@dataclass(frozen=True, slots=True, kw_only=True)
class BusConfig:
    """How a process joins the Zenoh network."""

    mode: str = "client"
    connect: tuple[str, ...] = (DEFAULT_CONNECT,)
    listen: tuple[str, ...] = ()
    config_file: Path | None = None
    credentials_file: Path | None = None


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """The common ``--vehicle/--mode/--connect/--listen/--config`` options."""
    g = parser.add_argument_group("zenoh")
    g.add_argument("--vehicle", default=keys.DEFAULT_VEHICLE, help="vehicle id (one key segment)")
    g.add_argument("--mode", choices=("client", "peer"), default="client", help="zenoh session mode")
    g.add_argument("-e", "--connect", action="append", default=None, metavar="ENDPOINT",
                   help=f"router endpoint to connect to (default {DEFAULT_CONNECT}); repeatable")
    g.add_argument("-l", "--listen", action="append", default=None, metavar="ENDPOINT",
                   help="endpoint to listen on (peer mode); repeatable")
    g.add_argument("-c", "--zenoh-config", type=Path, default=None, metavar="FILE",
                   help="zenoh json5 configuration file, applied before the options above")
    g.add_argument("--credentials", type=Path, default=None, metavar="FILE",
                   help="file with 'user:password' for an authenticating router "
                        f"(or set {CREDENTIALS_ENV[0]} / {CREDENTIALS_ENV[1]})")


def add_service_arguments(parser: argparse.ArgumentParser) -> None:
    """A service's shared options: ``--config``, ``--log-level``, ``--log-json`` and the zenoh
    options (:func:`add_bus_arguments`)."""
    config.add_arguments(parser)
    add_bus_arguments(parser)


def parse_service_args(parser: argparse.ArgumentParser, service: str, argv: list[str]) -> argparse.Namespace:
    """``parser.parse_args(argv)`` over the ``--config`` file's values for ``service``
    (built-in default < file < command line; see :mod:`protocol.config`)."""
    return config.parse(parser, service, argv)


@dataclass(frozen=True, slots=True)
class ServiceArgs:
    """A service's command line parsed by :func:`parse_service`: the namespace (the service's own
    options), the bus configuration, the checked vehicle id and the logging options."""

    ns: argparse.Namespace
    bus: BusConfig
    vehicle: str
    log: LogOptions


def parse_service(parser: argparse.ArgumentParser, service: str, argv: list[str]) -> ServiceArgs:
    """Every service's shared options added to ``parser`` (:func:`add_service_arguments`), ``argv``
    parsed over the ``--config`` file (:func:`parse_service_args`) and ``--vehicle`` checked: a bad
    one is ``parser.error`` (one line, exit 2)."""
    add_service_arguments(parser)
    ns = parse_service_args(parser, service, argv)
    try:
        vehicle = keys.check_vehicle(ns.vehicle)
    except ValueError as exc:
        parser.error(str(exc))
    return ServiceArgs(ns=ns, bus=bus_config_from_args(ns), vehicle=vehicle, log=log_options(ns))


def log_options(ns: argparse.Namespace) -> LogOptions:
    """The logging options of a namespace parsed with :func:`add_service_arguments`."""
    return LogOptions(level=ns.log_level, json=bool(ns.log_json))


def bus_config_from_args(ns: argparse.Namespace) -> BusConfig:
    return BusConfig(
        mode=ns.mode,
        connect=tuple(ns.connect) if ns.connect else (DEFAULT_CONNECT,),
        listen=tuple(ns.listen or ()),
        config_file=ns.zenoh_config,
        credentials_file=ns.credentials,
    )


def read_credentials(path: Path | None) -> tuple[str, str] | None:
    """``(user, password)`` from ``path`` (``user:password`` on its first line), from the
    environment, or None. Never from the command line."""
    path = path or (Path(os.environ[CREDENTIALS_FILE_ENV]) if os.environ.get(CREDENTIALS_FILE_ENV)
                    else None)
    if path is not None:
        text = Path(path).read_text(encoding="utf-8").strip().splitlines()
        if not text or ":" not in text[0]:
            raise ValueError(f"credentials file {path} must hold 'user:password' on its first line")
        user, password = text[0].split(":", 1)
        return user.strip(), password.strip()
    env_user, env_password = os.environ.get(CREDENTIALS_ENV[0]), os.environ.get(CREDENTIALS_ENV[1])
    if env_user and env_password:
        return env_user, env_password
    return None


def zenoh_config(bc: BusConfig) -> zenoh.Config:
    """A zenoh.Config that waits for its router forever and reconnects fast."""
    conf = zenoh.Config.from_file(str(bc.config_file)) if bc.config_file else zenoh.Config()
    conf.insert_json5("mode", json.dumps(bc.mode))
    if bc.connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(bc.connect)))
    if bc.listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(bc.listen)))
    conf.insert_json5("connect/timeout_ms", "-1")
    conf.insert_json5("connect/exit_on_failure", "false")
    conf.insert_json5("connect/retry", json.dumps(RETRY))
    conf.insert_json5("scouting/multicast/enabled", "false")
    creds = read_credentials(bc.credentials_file)
    if creds is not None:
        conf.insert_json5("transport/auth/usrpwd/user", json.dumps(creds[0]))
        conf.insert_json5("transport/auth/usrpwd/password", json.dumps(creds[1]))
    return conf


def open_session(bc: BusConfig) -> zenoh.Session:
    """Open the session; it blocks until the router answers (``connect/timeout_ms: -1``).

    While it blocks no Python signal handler can run, so SIGINT and SIGTERM get their default
    action (terminate at once) for that time, and the caller's handlers are restored when the
    session is open: a service waiting for its router can always be stopped.
    """
    conf = zenoh_config(bc)
    where = ", ".join(bc.connect) or "-"
    warn = threading.Timer(NO_ROUTER_WARNING_S, lambda: log.warning(
        "no Zenoh router or peer reachable at %s after %g s; still waiting (start one with "
        "'python -m deploy.router', or give the right --connect or [zenoh] connect)",
        where, NO_ROUTER_WARNING_S))
    warn.daemon = True
    import signal

    main = threading.current_thread() is threading.main_thread()
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)} if main else {}
    for sig in saved:
        signal.signal(sig, signal.SIG_DFL)
    # said only now: from this line on a signal stops the service at once
    log.info("connecting to %s (%s mode)", where, bc.mode)
    warn.start()
    try:
        return zenoh.open(conf)
    finally:
        warn.cancel()
        for sig, handler in saved.items():
            signal.signal(sig, handler)


@dataclass(frozen=True, slots=True)
class Inbound:
    """One received sample, handed from a Zenoh callback to the service loop."""

    tag: str
    payload: bytes
    key: str
    received: float  # [s] UNIX time of reception


class Bus:
    """One service's view of the bus: publishers, a bounded inbox, status and presence.

    ``service`` names the source in events and the status/alive keys.
    """

    def __init__(self, session: zenoh.Session, vehicle: str, service: str,
                 *, inbox_size: int = 4096, status: Callable[[], Status] | None = None,
                 announce: bool = True) -> None:
        self.session = session
        self.vehicle = keys.check_vehicle(vehicle)
        self.service = service
        self.inbox: queue.Queue[Inbound] = queue.Queue(maxsize=inbox_size)
        self.dropped = 0
        self.started = time.time()
        self._status = status
        self._lock = threading.Lock()
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._subs: list[Any] = []
        self._inputs: dict[str, list[Any]] = {}  # tag -> [key expression, samples, last reception [s]]
        self.queries_answered = 0
        # no callback: queries wait in a bounded ring (the oldest is dropped when it is full)
        # until the service loop answers them (serve)
        self._status_key = keys.status(vehicle, service)
        self._queryable = session.declare_queryable(keys.status(vehicle, service),
                                                    zenoh.handlers.RingChannel(QUERY_RING))
        self._token: Any = None
        if announce:
            self.announce()

    def announce(self) -> None:
        """Declare the liveliness token ``uuv/{v}/alive/{service}`` (presence)."""
        if self._token is None:
            self._token = self.session.liveliness().declare_token(keys.alive(self.vehicle, self.service))

    # ----------------------------------------------------------------- out
    def publish(self, key: str, msg: Message, *, reliable: bool = False) -> None:
        """Publish ``msg`` on ``key``. ``reliable`` blocks under congestion instead of dropping
        (use it for plans, events and commands)."""
        pub = self._publishers.get(key)
        if pub is None:
            cc = zenoh.CongestionControl.BLOCK if reliable else zenoh.CongestionControl.DROP
            prio = zenoh.Priority.INTERACTIVE_HIGH if reliable else zenoh.Priority.DATA
            pub = self.session.declare_publisher(key, encoding=_ENCODING, congestion_control=cc,
                                                 priority=prio)
            self._publishers[key] = pub
        pub.put(encode(msg))

    def event(self, kind: str, message: str, *, level: str = "info", goal_id: str | None = None,
              now: float | None = None, **data: Any) -> Event:
        ev = Event(stamp=time.time() if now is None else now, source=self.service, kind=kind,
                   level=level, message=message, goal_id=goal_id, data=data)
        logf = {"info": log.info, "warning": log.warning, "error": log.error}[level]
        logf("%s: %s%s", kind, message, f" (goal {goal_id})" if goal_id else "")
        self.publish(keys.event(self.vehicle), ev, reliable=True)
        return ev

    # ----------------------------------------------------------------- in
    def subscribe(self, key: str, tag: str | None = None, *, block: float = 0.0) -> None:
        """Deliver every sample on ``key`` to :attr:`inbox` tagged ``tag`` (default: key).

        With the inbox full a sample is dropped and counted (:attr:`dropped`), telemetry's fate;
        ``block`` [s] > 0 (commands: goals, cancels, map updates) waits up to that long for room
        first, which holds back the reliable channel and so the sender's
        ``CongestionControl.BLOCK`` put, instead of losing the command."""
        t = tag or key
        seen = self._inputs.setdefault(t, [key, 0, None])

        def on_sample(sample: zenoh.Sample) -> None:
            item = Inbound(t, bytes(sample.payload.to_bytes()), str(sample.key_expr), time.time())
            with self._lock:
                seen[1] += 1
                seen[2] = item.received
            try:
                if block > 0.0:
                    self.inbox.put(item, timeout=block)
                else:
                    self.inbox.put_nowait(item)
            except queue.Full:
                with self._lock:
                    self.dropped += 1

        self._subs.append(self.session.declare_subscriber(key, on_sample))

    def subscribe_liveliness(self, key: str, tag: str | None = None) -> None:
        """Deliver the appearance and disappearance of liveliness tokens matching ``key`` to
        :attr:`inbox` tagged ``tag`` (default: key), payload ``b"1"`` when a token appears and
        ``b""`` when it vanishes; tokens present already are delivered at once (history)."""
        t = tag or key

        def on_change(sample: zenoh.Sample) -> None:
            flag = b"1" if sample.kind == zenoh.SampleKind.PUT else b""
            try:
                self.inbox.put_nowait(Inbound(t, flag, str(sample.key_expr), time.time()))
            except queue.Full:
                with self._lock:
                    self.dropped += 1

        self._subs.append(self.session.liveliness().declare_subscriber(key, on_change, history=True))

    def get(self, timeout: float) -> Inbound | None:
        """The next inbound sample, or None after ``timeout`` [s]; answers waiting status
        queries first."""
        self.serve()
        try:
            return self.inbox.get(timeout=max(0.0, timeout))
        except queue.Empty:
            return None
        finally:
            self.serve()

    def drain(self, limit: int) -> Iterable[Inbound]:
        """Up to ``limit`` samples already waiting, without blocking."""
        self.serve()
        for _ in range(limit):
            try:
                yield self.inbox.get_nowait()
            except queue.Empty:
                return

    # ----------------------------------------------------------------- status
    def inputs(self, now: float) -> dict[str, dict[str, Any]]:
        """Per subscription (by tag): its key expression, the samples received and the age [s]
        of the latest at ``now`` (None before the first)."""
        with self._lock:
            return {tag: {"key": key, "samples": n,
                          "age_s": None if last is None else round(max(0.0, now - last), 3)}
                    for tag, (key, n, last) in self._inputs.items()}

    def serve(self) -> int:
        """Answer every waiting status query with ``status()``, on the caller's thread (the
        service loop); returns how many were answered. A service whose loop does not call
        :meth:`get` or :meth:`drain` calls this."""
        n = 0
        while True:
            try:
                query = self._queryable.try_recv()
            except Exception:  # the queryable is closed
                return n
            if query is None:
                return n
            try:
                st = self._status() if self._status else Status(
                    stamp=time.time(), service=self.service, state="running")
                if self._inputs and "inputs" not in st.details:
                    st = replace(st, details={**st.details, "inputs": self.inputs(time.time())})
                query.reply(self._status_key, encode(st), encoding=_ENCODING)  # its own key, not the query's
                n += 1
                self.queries_answered += 1
            except Exception:  # a status function must never take the service down
                log.exception("status query failed")
            finally:
                query.drop()

    def set_status(self, status: Callable[[], Status]) -> None:
        """Answer status queries with ``status()`` from now on."""
        self._status = status

    def uptime(self) -> float:
        return max(0.0, time.time() - self.started)

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self._subs.clear()
        for p in self._publishers.values():
            p.undeclare()
        self._publishers.clear()
        self._queryable.undeclare()
        if self._token is not None:
            self._token.undeclare()
            self._token = None


@dataclass
class Undecodable:
    """How many samples a :func:`subscribe_decoded` subscriber could not decode (and ignored)."""

    count: int = 0


def subscribe_decoded(session: zenoh.Session, key: str, cls: type[M], sink: Callable[[M], None], *,
                      lock: threading.Lock | None = None, undecodable: Undecodable | None = None) -> Any:
    """Declare a subscriber on ``key`` whose callback decodes each sample as ``cls`` and hands it
    to ``sink`` (under ``lock`` when given); a payload that does not decode is counted in
    ``undecodable`` and ignored. ``sink`` runs on Zenoh's thread: keep it short. Returns the
    subscriber (undeclare it when done)."""
    def on_sample(sample: zenoh.Sample) -> None:
        try:
            msg = decode(cls, bytes(sample.payload.to_bytes()))
        except ProtocolError:
            if undecodable is not None:
                undecodable.count += 1
            return
        if lock is None:
            sink(msg)
        else:
            with lock:
                sink(msg)

    return session.declare_subscriber(key, on_sample)


def subscribe_presence(session: zenoh.Session, key: str, alive: set[str], lock: threading.Lock) -> Any:
    """Keep ``alive`` (under ``lock``) the set of names, the last key segment, of the liveliness
    tokens matching ``key`` that are present now (those present already included). Returns the
    liveliness subscriber."""
    def on_change(sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with lock:
            if sample.kind == zenoh.SampleKind.PUT:
                alive.add(name)
            else:
                alive.discard(name)

    return session.liveliness().declare_subscriber(key, on_change, history=True)


def run_cli(service: str, parse_args: Callable[[list[str]], tuple[Any, LogOptions | str]],
            main: Callable[[Any, threading.Event], int], argv: list[str] | None = None) -> int:
    """A service's console script: parse ``argv`` (default: the command line) into its typed
    config and logging options, configure logging, run ``main(config, stop)`` until SIGINT or
    SIGTERM, and log ``stopped`` as its last line."""
    import sys

    config, opts = parse_args(sys.argv[1:] if argv is None else argv)
    if not isinstance(opts, LogOptions):
        opts = LogOptions(level=str(opts))
    configure_logging(service, opts.level, json=opts.json, vehicle=getattr(config, "vehicle", None))
    slog = logging.getLogger(service)
    stop = stop_on_signals()
    try:
        rc = main(config, stop)
    except Exception:  # one log line (JSON when asked), not a bare traceback on stderr
        slog.exception("%s failed", service)
        rc = 1
    slog.info("%s stopped (exit code %d)", service, rc)
    return rc
