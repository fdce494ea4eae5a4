"""Mission helpers shared by the closed-loop tests and the tracking benchmark: the 2D
scenario (14 x 12 m, a block in the middle, (2, 2) -> (11, 9)), flying one goal to its end,
swapping the simulator for one in another current, and checking the current estimate."""

from __future__ import annotations

import math
import time
from pathlib import Path

from bench.support.harness import Stack, scenario_toml, wait_for

SIZE = [14, 12]
BLOCK = [[x, y] for x in range(5, 9) for y in range(4, 8)]
START = [2.0, 2.0]
GOAL = [11.0, 9.0]


def write_scenario(tmp: Path, name: str, **kw) -> Path:
    path = tmp / f"{name}.toml"
    args = dict(size=SIZE, obstacles=BLOCK, start=START, current_speed=0.5, direction_deg=0.0)
    args.update(kw)
    path.write_text(scenario_toml(**args))
    return path


def restart_sim(st: Stack, scenario: Path) -> None:
    """A fresh vehicle at the start in a new current; a fresh estimator."""
    st.stop("sim")
    st.stop("estimator")
    st.scenario = scenario
    n_truth = len(st.rec.snapshot("truth"))
    st.start("sim", "estimator")
    st.wait_alive()
    wait_for(lambda: len(st.rec.snapshot("truth")) > n_truth + 5, 30, "truth from the new simulator")
    st.wait_vehicle_ready()  # GUIDED is refused until then ([sim] ekf_delay_s)


def converged_current(st: Stack, tol: float = 0.05) -> bool:
    cur, truth = st.rec.snapshot("current"), st.rec.snapshot("truth")
    if not cur or not truth:
        return False
    est, true = cur[-1].velocity, truth[-1].current
    return cur[-1].valid and math.dist(est[: len(true)], true) <= tol


def stack_report(st: Stack, since: int = 0, lines: int = 25) -> str:
    """What a failed wait needs to be understood: the events since event ``since``, the last
    NavState, the controller's and the simulator's status, the tail of the controller's log."""
    seen = [(e.kind, e.goal_id, e.message) for e in st.rec.snapshot("events")[since:]]
    nav = st.rec.snapshot("nav")
    out = [f"events since: {seen}", f"last nav: {nav[-1] if nav else None}"]
    for name in ("controller", "sim"):
        status = st.query_status(name, timeout=2.0)
        out.append(f"{name} status: {status.details if status is not None else None}")
    tail = st.log_text("controller").splitlines()[-lines:]
    return "\n".join([*out, "controller log (tail):", *tail])


def fly(st: Stack, goal_id: str, goal=GOAL, timeout: float = 60.0, must_end: bool = True):
    """Send a goal and wait for its end (arrival, no path, rejection); without ``must_end``
    give up quietly after ``timeout`` [s]. Returns (outcome, first plan, track, collided)."""
    n_ev = len(st.rec.snapshot("events"))
    t0 = time.time()
    st.send_goal(goal, goal_id)
    st.wait_event("goal_accepted", goal_id, timeout=15, since=n_ev)
    plan = wait_for(lambda: next((p for p in st.rec.snapshot("plans") if p.goal_id == goal_id), None),
                    10, "the plan")

    def done():
        st.check_running()
        for e in st.rec.snapshot("events")[n_ev:]:
            if e.kind == "goal_reached" and e.goal_id == goal_id:
                return "reached"
            if e.kind in ("no_path", "goal_rejected") and e.goal_id == goal_id:
                return e.kind
        return None

    if must_end:
        try:
            outcome = wait_for(done, timeout, f"arrival of {goal_id}")
        except AssertionError as exc:
            raise AssertionError(f"{exc}\n{stack_report(st, n_ev)}") from None
    else:
        deadline = time.monotonic() + timeout
        while (outcome := done()) is None and time.monotonic() < deadline:
            time.sleep(0.1)
    track = st.track_between(t0, time.time())
    collided = any(t.collided for t in st.rec.snapshot("truth") if t.stamp >= t0)
    return outcome, plan, track, collided


def over_ground_scenario(path: str, *, current_speed: float, direction_deg: float, sim: str = "",
                         semantics: str = "over_ground") -> str:
    """A 60 x 60 m open 2D scenario for one straight flight from (10, 30) m, written to ``path``."""
    text = "\n".join([
        "[map]", "size = [60, 60]", "obstacles = []", "cell_size = 1.0", "",
        "[vehicle]", "start = [10.0, 30.0]", "speed = 1.0", "max_speed = 2.0",
        f'velocity_semantics = "{semantics}"', "",
        "[current]", 'model = "uniform"', f"speed = {current_speed}", f"direction_deg = {direction_deg}", "",
        "[sim]", "ekf_delay_s = 1.0", sim, ""])
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)
    return path
