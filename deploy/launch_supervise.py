"""The launcher's waits and supervision: until the services are up, then the hold goal, the
scenario's goal once the vehicle is engaged and the current estimate has settled, the progress
and every goal's summary, until a child dies, the deadline passes or the mission ends.
Step by step: docs/operating.md, "The launcher"."""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from pathlib import Path

import zenoh

from deploy.goal_summary import GoalLedger
from deploy.launch_children import SERVICES, ardusub_depth
from deploy.launch_monitor import Monitor, watch
from deploy.procs import Child, last_line
from protocol import keys
from protocol.bus import subscribe_presence
from protocol.codec import ENCODING, encode
from protocol.messages import Goal, Truth
from protocol.scenario import Scenario
from sim.currents import CurrentField, make_current

HOLD_GOAL = "launch-hold"
#: the estimate follows a change of the current within ~2 s (docs/velocity-semantics.md): the goal waits
#: this long after the vehicle is held in the scenario's current
ESTIMATE_SETTLE_S = 3.0
#: ArduSub (SITL): the scenario's goal also waits until the vehicle holds still at the hold point, its
#: navigation within HOLD_RADIUS [m] of it and slower than HOLD_SPEED [m/s] for HOLD_STILL_S [s], at most
#: HOLD_SETTLE_MAX_S [s] after the estimate settled. GUIDED's velocity loop takes a current's drag into its
#: integrator over 10-20 s; a first goal flown before that went faster downstream and left its plan by
#: 0.21-0.23 m in 0.9 m/s, 0.17 m after this wait (docs/paper.md, "The first flight after a boot")
HOLD_RADIUS = 0.1
HOLD_SPEED = 0.05
HOLD_STILL_S = 2.0
HOLD_SETTLE_MAX_S = 20.0


#: [m] a 2D scenario on ArduSub is flown at its [sim] depth (the controller's --depth): the vehicle, booted at
#: the surface, dives there while it holds, and is still only within this of it
HOLD_DEPTH = 0.2


class StillWatch:
    """How long [s] the navigation has stayed within ``radius`` [m] of ``point`` and slower than
    ``speed`` [m/s], from the positions and velocities given to :meth:`update` (pure). With ``depth``
    (a 2D point flown at that depth [m]) also within :data:`HOLD_DEPTH` of it, its vertical speed
    counted."""

    def __init__(self, point: tuple[float, ...], radius: float = HOLD_RADIUS,
                 speed: float = HOLD_SPEED, depth: float | None = None) -> None:
        self.point, self.radius, self.speed, self.depth = tuple(point), radius, speed, depth
        self.since = math.inf

    def update(self, now: float, position: tuple[float, ...], velocity: tuple[float, ...]) -> float:
        """Take one navigation sample at ``now`` [s]; the time it has been still for [s] (0: not still)."""
        n = len(self.point)
        dz = abs(position[n] - self.depth) if self.depth is not None and len(position) > n else None
        m = n + 1 if dz is not None and len(velocity) > n else n
        still = (math.dist(position[:n], self.point) <= self.radius
                 and math.sqrt(sum(v * v for v in velocity[:m])) <= self.speed
                 and (dz is None or dz <= HOLD_DEPTH))
        self.since = min(self.since, now) if still else math.inf
        return now - self.since if still else 0.0


def child_died(children: list[Child]) -> bool:
    """True (each reported on stderr with its last line) when a child has exited."""
    dead = [c for c in children if c.proc.poll() is not None]
    for c in dead:
        print(f"launch: {c.name} exited with code {c.proc.returncode} "
              f"(see {c.log.name}){last_line(Path(c.log.name))}", file=sys.stderr, flush=True)
    return bool(dead)


def stack_failed(children: list[Child], deadline: float) -> bool:
    """True (said on stderr) when a child has exited or the monotonic ``deadline`` has passed."""
    if child_died(children):
        return True
    if time.monotonic() > deadline:
        print("launch: timeout", file=sys.stderr, flush=True)
        return True
    return False


def wait_for_services(session: zenoh.Session, vehicle: str, children: list[Child], stop: threading.Event,
                      timeout: float) -> bool | int:
    """Wait until the planner, the estimator and the controller have announced their presence: True;
    else the launcher's exit code (1: a child died or ``timeout`` [s], 0 < timeout, passed; 0: stopped)."""
    alive: set[str] = set()
    lock = threading.Lock()
    sub = subscribe_presence(session, keys.alive_all(vehicle), alive, lock)
    deadline = time.monotonic() + timeout if timeout > 0 else math.inf
    try:
        while not stop.wait(0.1):
            if stack_failed(children, deadline):
                return 1
            with lock:
                if {"planner", "estimator", "controller"} <= alive:
                    print("launch: planner, estimator and controller up", flush=True)
                    return True
        return 0
    finally:
        sub.undeclare()


def current_on(truth: Truth, field: CurrentField, origin: tuple[float, ...] = ()) -> bool:
    """The truth's current is the scenario's at the truth's position (local; ``origin``: where local
    0 lies in the scenario's frame) within 0.02 m/s: the vehicle's water current has been turned on."""
    p = tuple(x + o for x, o in zip(truth.position, origin or (0.0,) * len(truth.position), strict=True))
    return math.dist(truth.current, field.current_at(p, truth.sim_time)) < 0.02


def send_goal(session: zenoh.Session, vehicle: str, goal: Goal) -> None:
    """Put ``goal`` on the vehicle's goal key (blocking under congestion: a goal is never dropped)."""
    session.put(keys.goal(vehicle), encode(goal), encoding=zenoh.Encoding(ENCODING),
                congestion_control=zenoh.CongestionControl.BLOCK)


def supervise(session: zenoh.Session, sc: Scenario, vehicle: str, children: list[Child],
              stop: threading.Event, ns: argparse.Namespace, hold_first: bool = False,
              match_current: bool = False, current_origin: tuple[float, ...] = ()) -> int:
    """Watch the stack and send the scenario's goal once it is ready. ``hold_first``: first a
    goal at the start, so that the controller engages the vehicle (it engages on its first plan;
    a vehicle refuses GUIDED until its EKF has a position: ~40 s for ArduSub SITL, ``[sim]
    ekf_delay_s`` for the simulator) and the vehicle holds there instead of drifting; the
    scenario's goal follows once the vehicle is GUIDED and armed and the estimate has settled
    (``match_current``, ArduSub SITL: and the truth bridge, or the JSON physics, has turned the
    scenario's current on: the truth's current is the scenario's at the truth's position, which is
    ``current_origin`` + the truth's local position in the original scenario's frame)."""
    m = Monitor(ledger=GoalLedger(sc.ndim))
    subs = watch(session, vehicle, m)
    t_start = time.monotonic()
    deadline = t_start + ns.timeout if ns.timeout > 0 else math.inf
    goal_sent = sc.goal is None
    hold_sent = not hold_first
    field = make_current(sc.current, sc.ndim) if match_current else None
    ready_since = math.inf
    settled_since = math.inf
    still: StillWatch | None = None  # ArduSub: the vehicle holding still at the hold point
    still_for = 0.0
    last_progress = 0.0
    announced: set[str] = set()
    rc = 0
    try:
        while not stop.wait(0.1):
            if stack_failed(children, deadline):
                return 1
            with m.lock:
                alive, nav, cur, sp, truth = set(m.alive), m.nav, m.current, m.setpoint, m.truth
                # --no-gps: not before the EKF has its origin (GUIDED on relative aiding alone
                # was seen to end in a stall, docs/dvl.md "Flying without GPS")
                origin_ok = m.origin or not getattr(ns, "no_gps", False)
                evs, m.new_events = m.new_events, []
                ended, m.new_summaries = m.new_summaries, []
            for name in sorted(alive - announced):
                print(f"launch: {name} up", flush=True)
            announced |= alive
            # settled: the filter converged (its own sigma); the thrust model's systematic part
            # (model_sigma) does not shrink by waiting, so it is not waited for
            settled = cur is not None and cur.valid and max(cur.filter_sigma) <= ns.current_sigma
            if not hold_sent and set(SERVICES) <= alive and nav is not None and origin_ok:
                hold = Goal(stamp=time.time(), position=tuple(nav.position[: sc.ndim]), id=HOLD_GOAL,
                            speed=sc.speed)
                send_goal(session, vehicle, hold)
                hold_sent = True
                still = StillWatch(hold.position, depth=ardusub_depth(sc)) if match_current else None
                print("launch: hold goal at the start sent (engages the vehicle once its EKF has a "
                      "position)", flush=True)
            if hold_first:
                ready = (nav is not None and nav.armed and nav.mode == "GUIDED" and truth is not None
                         and (field is None or current_on(truth, field, current_origin)))
                ready_since = min(ready_since, time.monotonic()) if ready else math.inf
                # an estimate settled before the vehicle was held in its current is not yet the current's
                settled = settled and time.monotonic() - ready_since >= ESTIMATE_SETTLE_S
            if still is not None and nav is not None and not goal_sent:
                still_for = still.update(time.monotonic(), nav.position, nav.velocity)
            settled_since = min(settled_since, time.monotonic()) if settled else math.inf
            if settled and still is not None and still_for < HOLD_STILL_S and not goal_sent:
                settled = time.monotonic() - settled_since >= HOLD_SETTLE_MAX_S
                if settled:
                    print(f"launch: the vehicle not still within {HOLD_RADIUS:g} m of the hold point after "
                          f"{HOLD_SETTLE_MAX_S:g} s: the goal goes anyway", flush=True)
            if not goal_sent and set(SERVICES) <= alive and nav is not None and settled:
                assert sc.goal is not None and cur is not None
                if still is not None and still_for >= HOLD_STILL_S:
                    print(f"launch: holding still at the start (within {HOLD_RADIUS:g} m, "
                          f"{HOLD_STILL_S:g} s)", flush=True)
                print("launch: current estimate " + ", ".join(f"{c:+.3f}" for c in cur.velocity)
                      + f" m/s (sigma {max(cur.sigma):.3f}, filter {max(cur.filter_sigma):.3f})", flush=True)
                goal = Goal(stamp=time.time(), position=sc.goal, id="scenario-goal", speed=sc.speed)
                send_goal(session, vehicle, goal)
                goal_sent = True
                print(f"launch: goal {list(sc.goal)} m sent", flush=True)
            for e in evs:
                if e.kind in ("goal_accepted", "goal_rejected", "plan_ready", "no_path", "goal_reached",
                              "goal_cancelled", "collision", "failsafe", "error"):
                    print(f"launch: [{e.source}] {e.kind}: {e.message}", flush=True)
            for g in ended:
                if g.goal_id != HOLD_GOAL:
                    print(g.text(), flush=True)
            for e in evs:
                if e.kind == "goal_reached" and e.goal_id != HOLD_GOAL and ns.exit_on_arrival:
                    return 0
                if e.kind in ("no_path", "goal_rejected") and ns.exit_on_arrival and \
                        e.goal_id == "scenario-goal":
                    return 3
            if goal_sent and sp is not None and sp.goal_id is not None and \
                    time.monotonic() - last_progress >= 2.0:
                last_progress = time.monotonic()
                print(f"launch: distance to go {sp.distance_to_go:6.2f} m, cross-track "
                      f"{sp.cross_track:4.2f} m, v_plan "
                      + ", ".join(f"{v:+.2f}" for v in sp.v_plan) + " m/s, sent "
                      + ", ".join(f"{v:+.2f}" for v in (sp.v_plan if sp.v_sent is None else sp.v_sent))
                      + f" m/s ({sp.semantics.replace('_', ' ')})", flush=True)
    finally:
        for s in subs:
            s.undeclare()  # type: ignore[attr-defined]
    return rc
