"""The simulated vehicle's IO: the ArduSub emulator (:mod:`sim.emulator`) on its MAVLink links, and
the loop that runs it with its world (:mod:`sim.world`) at a fixed rate, sim time equal to wall time
(behind it only while the machine cannot run the loop as fast as wall time passes).

What the vehicle answers is docs/conformance.md; the Zenoh side is :mod:`sim.service`.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from protocol.mavlink import link as ml_link
from sim.emulator import ArduSub, Outbox
from sim.physics import BodyState
from sim.world import World

log = logging.getLogger(__name__)

MAX_MESSAGES_PER_POLL = 500
MAX_CATCH_UP = 2.0  # [s] a longer stall is skipped (counted), not integrated
LATE_TICKS = 2.0  # a tick later than this many periods replays a position + velocity target stream
#: An overloaded loop (the tick after a tick that overran its deadline) integrates at most this many
#: periods; the rest of the elapsed time is dropped (``slipped``). Integrating all of it costs in
#: proportion to it, so a loop that got less CPU than its physics needs fell further behind at every
#: tick: ticks of 0.5, 1, 1.6, 3 s, the vehicle flying each open loop, its telemetry silent meanwhile
#: (on a busy 2-core machine the companion lost the link and the vehicle left its path by 1 m).
OVERLOAD_TICKS = 2
#: A tick is late when more than this many periods passed since the previous one; the loop is
#: behind (overloaded) when a late tick overran its deadline too. A tick of one period that overran
#: was stopped (SIGSTOP, a GC pause) while it ran, not overloaded: the next tick integrates the stall.
LATE_TICK = 1.25
SETPOINT = "SET_POSITION_TARGET_LOCAL_NED"


@dataclass(slots=True, eq=False)
class Link:
    """One MAVLink endpoint of the vehicle, as one of ArduSub's serial ports: its pymavlink
    connection ``conn`` (from :func:`protocol.mavlink.link.connect`), a ``name`` for status (its
    connection string) and what was sent on it."""

    conn: Any
    name: str = ""
    counts: Counter[str] = field(default_factory=Counter)


class MavlinkVehicle:
    """``emulator`` on ``conn``: a pymavlink connection, a :class:`Link`, or a sequence of them,
    one per link of the emulator (the first the companion's). :meth:`poll` reads every link and
    hands each message to the emulator; :meth:`update` and :meth:`send_due` send what it
    returns. ``signed``: the links check MAVLink 2 signatures (their counts are in :meth:`stats`).
    """

    def __init__(self, conn: object | Sequence[object], emulator: ArduSub, *, signed: bool = False) -> None:
        conns = list(conn) if isinstance(conn, (list, tuple)) else [conn]
        if len(conns) != len(emulator.links):
            raise ValueError(f"{len(conns)} connection(s) for an emulator of {len(emulator.links)} link(s)")
        self.links = [c if isinstance(c, Link) else Link(c) for c in conns]
        self.emulator = emulator
        self.signed = signed
        self.counts: Counter[str] = Counter()

    @property
    def world(self) -> World:
        return self.emulator.world

    @property
    def conn(self) -> Any:
        """The first link's connection (the companion's)."""
        return self.links[0].conn

    # ----------------------------------------------------------------- receive
    def poll(self, now: float, limit: int = MAX_MESSAGES_PER_POLL, stop_at: str | None = None) -> int:
        """Handle up to ``limit`` waiting messages of each link; returns how many were read. With
        ``stop_at`` (a message type) a link's reading stops after the first message of that type."""
        return sum(self._poll_link(i, now, limit, stop_at) for i in range(len(self.links)))

    def _poll_link(self, index: int, now: float, limit: int, stop_at: str | None = None) -> int:
        link = self.links[index]
        n = 0
        for n in range(1, limit + 1):
            try:
                msg = link.conn.recv_match(blocking=False, timeout=0.01)
            except (OSError, ml_link.MAVError) as exc:
                self.counts["receive_errors"] += 1
                log.warning("MAVLink receive failed on %s: %s", link.name or "link", exc)
                return n
            if msg is None:
                return n - 1
            try:
                self.send(self.emulator.handle(msg, now, index))
            except Exception:  # a message must never stop the vehicle: count, log, go on
                self.counts["handler_errors"] += 1
                log.exception("failed to handle %s", msg.get_type())
            if stop_at is not None and msg.get_type() == stop_at:
                return n
        return n

    # ----------------------------------------------------------------- send
    def update(self, now: float) -> None:
        self.send(self.emulator.update(now))

    def send_due(self, now: float) -> None:
        self.send(self.emulator.due(now))

    def send(self, outbox: Outbox) -> None:
        """Each link's messages of ``outbox`` on that link."""
        for link, msgs in zip(self.links, outbox, strict=True):
            for msg in msgs:
                self._send_on(link, msg)

    def _send_on(self, link: Link, msg: ml_link.Message) -> None:
        try:
            link.conn.mav.send(msg)
            self.counts["sent"] += 1
            link.counts["sent"] += 1
        except OSError as exc:  # nobody listening yet, network down: telemetry is best effort
            self.counts["send_errors"] += 1
            link.counts["send_errors"] += 1
            log.debug("MAVLink send failed on %s: %s", link.name or "link", exc)

    # ----------------------------------------------------------------- status
    def stats(self) -> dict[str, int]:
        out = dict(self.emulator.counts)
        out.update(self.counts)
        if self.signed:
            signing: Counter[str] = Counter()
            for link in self.links:
                signing.update(ml_link.signing_stats(link.conn))
            out.update({f"signing_{k}": v for k, v in signing.items()})
        return out

    def link_stats(self) -> list[dict[str, Any]]:
        """Per link: its name and what it received and sent."""
        return [{"name": link.name, **dict(state.counts), **dict(link.counts)}
                for link, state in zip(self.links, self.emulator.links, strict=True)]


# --------------------------------------------------------------------------- loop
@dataclass(frozen=True, slots=True)
class Tick:
    """What one loop iteration did: sim time [s], whether a collision started."""

    sim_time: float
    collision_started: bool


class SimLoop:
    """Runs a :class:`MavlinkVehicle` and its world at ``rate_hz`` with sim time == wall time.

    Ticks are scheduled on absolute deadlines ``t0 + k / rate_hz`` of ``time.monotonic`` (no
    drift); each tick integrates exactly the wall time elapsed since the previous one (in
    substeps), so a late tick does not slow the simulated clock. A stall longer than
    :data:`MAX_CATCH_UP` is skipped and counted. A tick that follows a late tick that overran (the
    loop itself is behind: the machine gives it less CPU than it needs) integrates at most
    :data:`OVERLOAD_TICKS` periods, and the simulated clock falls behind wall time by the rest
    (``slipped`` [s]): slower, never silent.
    """

    def __init__(self, vehicle: MavlinkVehicle, *, rate_hz: float = 50.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not (math.isfinite(rate_hz) and 1.0 <= rate_hz <= 1000.0):
            raise ValueError(f"rate_hz must lie in [1, 1000], got {rate_hz}")
        self.vehicle = vehicle
        self.period = 1.0 / rate_hz
        self.clock = clock
        self.t0 = clock()
        self.last = self.t0
        self.ticks = 0
        self.overruns = 0
        self.stalls = 0
        self.replays = 0  # late ticks whose queued position + velocity targets were replayed
        self.behind = False  # the previous tick was late and overran its deadline (set by run)
        self.late = False  # more than LATE_TICK periods passed before the last tick
        self.slipped = 0.0  # [s] elapsed time not integrated because the loop was overloaded
        self.overloaded = 0  # ticks whose integration was cut to OVERLOAD_TICKS periods
        self.lock = threading.Lock()  # held while a tick changes the state

    @property
    def sim_time(self) -> float:
        return self.vehicle.world.state.t

    def tick(self) -> Tick:
        now = self.clock()
        dt = now - self.last
        self.last = now
        self.late = dt > LATE_TICK * self.period
        if self.behind and dt > OVERLOAD_TICKS * self.period:
            self.overloaded += 1
            self.slipped += dt - OVERLOAD_TICKS * self.period
            dt = OVERLOAD_TICKS * self.period
        v, emu, world = self.vehicle, self.vehicle.emulator, self.vehicle.world
        if (emu.position_target is not None and LATE_TICKS * self.period < dt <= MAX_CATCH_UP):
            return self._replay(dt)
        with self.lock:
            t = world.state.t
            v.poll(t)
            cmd: np.ndarray = emu.command(t)
            if dt > MAX_CATCH_UP:
                self.stalls += 1
                world.state = BodyState(world.state.position, world.state.water_velocity, now - self.t0)
                dt = 0.0
            world.yaw = emu.yaw
            started = world.advance(dt, cmd, emu.engaged(), emu.posvel_command(t)) if dt > 0.0 else False
            v.update(world.state.t)
            v.send_due(world.state.t)
        self.ticks += 1
        return Tick(world.state.t, started)

    def _replay(self, dt: float) -> Tick:
        """A late tick while position + velocity targets are flown: the targets that queued up
        meanwhile are taken one per period of the overdue interval, as ArduSub takes each on arrival
        (integrating the whole interval under the newest one, moved on by its velocity, would put the
        target ahead of any the controller sent)."""
        v, emu, world = self.vehicle, self.vehicle.emulator, self.vehicle.world
        n = max(1, math.ceil(dt / self.period - 1e-9))
        h = dt / n
        started = False
        with self.lock:
            for k in range(n):
                t = world.state.t
                v.poll(t, stop_at=None if k == n - 1 else SETPOINT)
                world.yaw = emu.yaw
                started = world.advance(h, emu.command(t), emu.engaged(), emu.posvel_command(t)) or started
            v.update(world.state.t)
            v.send_due(world.state.t)
        self.ticks += 1
        self.replays += 1
        return Tick(world.state.t, started)

    def run(self, stop: threading.Event, on_tick: Callable[[Tick], None] | None = None,
            max_ticks: int | None = None) -> None:
        """Tick until ``stop`` is set (or ``max_ticks``)."""
        k = 0
        limit = max_ticks if max_ticks is not None else 2**62
        while not stop.is_set() and k < limit:
            k += 1
            tk = self.tick()
            if on_tick is not None:
                on_tick(tk)
            deadline = self.t0 + k * self.period
            delay = deadline - self.clock()
            self.behind = delay < 0.0 and self.late
            if delay < 0.0:
                self.overruns += 1
                if delay < -10 * self.period:  # far behind: re-anchor instead of bursting
                    k = int((self.clock() - self.t0) / self.period)
                continue
            stop.wait(delay)
