"""A lawn-mower survey flown without GPS: ArduSub SITL on the project's physics with its EKF3 on the
simulated DVL A50 (``deploy.launch --sitl ardusub --physics json --no-gps``), in a uniform current.

    python bench/bench_nogps.py [--legs N] [--leg M] [--spacing M] [--current M/S] [--json OUT]
                                [--plot FILE.png]

The launcher runs the stack (no goal of its own); this script, on the launcher's router, sends the
survey's goals one after the other once the vehicle is engaged (armed in GUIDED) and records the truth
(``uuv/{v}/sim/truth``) and the EKF's position (``uuv/{v}/nav``). Per goal: the time to arrival and the
true distance to the goal then; over the survey: the true cross-track (every Truth sample against the
straight leg it flies; the map is open, so the plan is that leg; also without the metre at either end,
the turns), and the EKF's horizontal drift against
the truth at the end as a percentage of the true distance travelled, and its growth (``drift``: once a
second of sim time, the EKF's error against the true distance travelled so far; ``--plot`` draws it,
needs ``.[plot]``). Times are the physics' sim time
(SITL runs in lock-step with it, slower than real time on a loaded machine) and wall time.
docs/dvl.md, "Flying without GPS", has the numbers measured with it. Needs ``$ARDUSUB_SITL``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.support import nogps
from protocol import keys
from protocol.bus import subscribe_decoded
from protocol.codec import ENCODING, encode
from protocol.messages import CurrentEstimate, Event, Goal, NavState, Setpoint, Truth
from sitl.frame import to_toml

VEHICLE = "survey1"
TURN_M = 1.0  # [m] of each leg's ends left out of the inner cross-track (the turns)


def survey_goals(legs: int, leg: float, spacing: float) -> list[tuple[float, float]]:
    """The lawn-mower's turning points in the local frame (start at 0): legs north, stepping east."""
    out: list[tuple[float, float]] = []
    for i in range(legs):
        east = i * spacing
        north = leg if i % 2 == 0 else 0.0
        if i > 0:
            out.append((leg if i % 2 == 1 else 0.0, east))
        out.append((north, east))
    return out


Point = tuple[float, float]


def segment_distance(p: Point, a: Point, b: Point) -> tuple[float, float]:
    """(distance of ``p`` from the segment a-b [m], how far along it its foot lies [m])."""
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    n2 = dx * dx + dy * dy
    s = 0.0 if n2 == 0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / n2))
    return math.hypot(p[0] - ax - s * dx, p[1] - ay - s * dy), s * math.sqrt(n2)


def drift_series(navs: list[NavState], truths: list[Truth],
                 every_s: float = 1.0) -> list[tuple[float, float, float]]:
    """(sim time since the first Truth [s], true distance travelled by then [m], the EKF's horizontal error
    then [m]) once every ``every_s`` of sim time: each Truth sample paired with the NavState nearest it in
    time (both lists in arrival order)."""
    out: list[tuple[float, float, float]] = []
    if not navs or not truths:
        return out
    t0, travelled, j = truths[0].sim_time or 0.0, 0.0, 0
    next_t = t0
    for k, t in enumerate(truths):
        if k:
            travelled += math.dist(truths[k - 1].position[:2], t.position[:2])
        st = t.sim_time or 0.0
        if st < next_t:
            continue
        next_t = st + every_s
        while j + 1 < len(navs) and abs(navs[j + 1].stamp - t.stamp) <= abs(navs[j].stamp - t.stamp):
            j += 1
        out.append((st - t0, travelled, math.dist(navs[j].position[:2], t.position[:2])))
    return out


def plot_drift(result: dict[str, Any], path: Path) -> None:
    """The EKF's error against the distance travelled, with the 1 % line (the target)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sim.plotstyle import SERIES

    _, dist, err = zip(*result["drift"], strict=True)
    fig, ax = plt.subplots(figsize=(7.0, 3.6), dpi=120)
    ax.plot(dist, err, label="EKF3 on the DVL: horizontal error", **SERIES[0])
    ax.plot([0.0, dist[-1]], [0.0, 0.01 * dist[-1]], label="1 % of the distance travelled", **SERIES[1])
    ax.set_xlabel("true distance travelled [m]")
    ax.set_ylabel("EKF position error [m]")
    ax.set_title(f"Survey without GPS: {result['legs']} legs of {result['leg_m']:g} m in "
                 f"{result['current_m_s']:g} m/s, {result['sim_s'] / 60:.1f} min")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def scenario(legs: int, leg: float, spacing: float, current: float) -> dict[str, Any]:
    size = [int(leg) + 8, int((legs - 1) * spacing) + 8]
    return {"map": {"size": size, "obstacles": [[size[0] - 1, size[1] - 1]], "cell_size": 1.0},
            "vehicle": {"start": [3.0, 3.0], "speed": 0.8, "max_speed": 2.0},
            "current": {"model": "uniform", "speed": current, "direction_deg": 90.0},
            "sim": {"origin": [47.0, 8.0]}}


def run(legs: int, leg: float, spacing: float, current: float, tmp: Path, log: Any = print,
        heading_offset: float = 0.0) -> dict[str, Any]:
    scen = tmp / "survey.toml"
    scen.write_text(to_toml(scenario(legs, leg, spacing, current)), encoding="utf-8")
    extra: list[str] = []
    if heading_offset:  # the DVL client's [dvl] heading_offset, through the vehicle file
        vehicle_file = tmp / "vehicle.toml"
        vehicle_file.write_text(f"[dvl]\nheading_offset = {heading_offset!r}\n", encoding="utf-8")
        extra = ["--config", str(vehicle_file)]
    goals = survey_goals(legs, leg, spacing)
    lock = threading.Lock()
    truths: list[Truth] = []
    navs: list[NavState] = []
    events: list[Event] = []
    setpoints: list[Setpoint] = []
    estimates: list[CurrentEstimate] = []
    result: dict[str, Any] = {"goals": [], "legs": legs, "leg_m": leg, "spacing_m": spacing,
                              "current_m_s": current, "heading_offset_deg": heading_offset}
    with nogps.launched(VEHICLE, scen, tmp, extra, router_timeout=60.0, grace=20.0) as stack:
        proc, session = stack.proc, stack.session
        stack.subs += [subscribe_decoded(session, keys.truth(VEHICLE), Truth, truths.append, lock=lock),
                       subscribe_decoded(session, keys.nav(VEHICLE), NavState, navs.append, lock=lock),
                       subscribe_decoded(session, keys.event(VEHICLE), Event, events.append, lock=lock),
                       subscribe_decoded(session, keys.setpoint(VEHICLE), Setpoint, setpoints.append,
                                         lock=lock),
                       subscribe_decoded(session, keys.current(VEHICLE), CurrentEstimate, estimates.append,
                                         lock=lock)]
        deadline = time.monotonic() + 240.0
        while not (navs and navs[-1].armed and navs[-1].mode == "GUIDED"):
            if time.monotonic() > deadline or proc.poll() is not None:
                raise RuntimeError("the vehicle was not engaged")
            time.sleep(0.2)
        time.sleep(3.0)  # the launcher's hold settles
        with lock:
            t0 = len(truths)
            prev = truths[-1].position[:2]
        start_point = (float(prev[0]), float(prev[1]))
        a = start_point
        xt_max = 0.0
        xt_sum = 0.0
        xt_n = 0
        xt_inner = 0.0
        for i, g in enumerate(goals):
            gid = f"survey-{i}"
            sent = time.monotonic()
            session.put(keys.goal(VEHICLE), encode(Goal(stamp=time.time(), position=g, id=gid)),
                        encoding=zenoh.Encoding(ENCODING))
            with lock:
                k0, s0, e0 = len(truths), len(setpoints), len(estimates)
                sim0 = truths[-1].sim_time
            while True:
                with lock:
                    done = [e for e in events if e.goal_id == gid and e.kind in
                            ("goal_reached", "no_path", "goal_rejected")]
                if done:
                    break
                if time.monotonic() - sent > 120.0 + 8.0 * math.dist(a, g) or proc.poll() is not None:
                    raise RuntimeError(f"goal {gid} not reached")
                time.sleep(0.05)
            with lock:
                seg = truths[k0:]
                last = truths[-1]
                sps, ests = setpoints[s0:], estimates[e0:]
            length = math.dist(a, g)
            for t in seg:
                d, along = segment_distance((t.position[0], t.position[1]), a, g)
                xt_max = max(xt_max, d)
                xt_sum += d
                xt_n += 1
                if TURN_M <= along <= length - TURN_M:
                    xt_inner = max(xt_inner, d)
            arrival = math.dist(last.position[:2], g)
            took = time.monotonic() - sent
            sim_took = (last.sim_time or 0.0) - (sim0 or 0.0)
            # what the controller asked (over ground) and the estimate's uncertainty it slowed for
            asked = [math.hypot(*sp.v_desired[:2]) for sp in sps]
            sent_ = [math.hypot(*(sp.v_sent or sp.v_plan)[:2]) for sp in sps]
            sig = [math.hypot(*e.sigma[:2]) for e in ests]
            result["goals"].append({"goal": list(g), "event": done[0].kind, "wall_s": took, "sim_s": sim_took,
                                    "true_distance_m": arrival,
                                    "true_speed_m_s": length / sim_took if sim_took > 0 else math.nan,
                                    "v_desired_mean_m_s": sum(asked) / max(len(asked), 1),
                                    "v_sent_mean_m_s": sum(sent_) / max(len(sent_), 1),
                                    "sigma_mean_m_s": sum(sig) / max(len(sig), 1)})
            log(f"goal {i} {g}: {done[0].kind} in {sim_took:.1f} s of sim time ({took:.1f} s wall), "
                f"truth {arrival:.2f} m from it; v_desired {result['goals'][-1]['v_desired_mean_m_s']:.2f}, "
                f"sent {result['goals'][-1]['v_sent_mean_m_s']:.2f} m/s, sigma "
                f"{result['goals'][-1]['sigma_mean_m_s']:.3f} m/s (means)")
            a = g
        with lock:
            track = [t.position[:2] for t in truths[t0:]]
            drift, _ = nogps.ekf_error(navs[-1], truths)
            result["drift"] = drift_series(list(navs), truths[t0:])
        travelled = sum(math.dist(p, q) for p, q in zip(track, track[1:], strict=False))
        sim_s = (truths[-1].sim_time or 0.0) - (truths[t0].sim_time or 0.0)
        result.update({"sim_s": sim_s, "travelled_m": travelled, "ekf_error_m": drift,
                       "ekf_drift_percent": 100.0 * drift / travelled if travelled > 0 else math.nan,
                       "cross_track_max_m": xt_max, "cross_track_mean_m": xt_sum / max(xt_n, 1),
                       "cross_track_max_inner_m": xt_inner,
                       "collisions": max((t.collisions for t in truths), default=0)})
        return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--legs", type=int, default=4)
    p.add_argument("--leg", type=float, default=20.0, help="[m]")
    p.add_argument("--spacing", type=float, default=4.0, help="[m]")
    p.add_argument("--current", type=float, default=0.3, help="[m/s] towards east")
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--heading-offset", type=float, default=0.0, metavar="DEG",
                   help="the DVL client's [dvl] heading_offset (docs/dvl.md, \"Heading alignment\")")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE.png",
                   help="draw the EKF's error against the distance travelled (needs .[plot])")
    ns = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench-nogps-") as d:
        try:
            res = run(ns.legs, ns.leg, ns.spacing, ns.current, Path(d), heading_offset=ns.heading_offset)
        except RuntimeError as exc:  # the launcher's last words say why
            out = Path(d) / "launch.out"
            tail = out.read_text(errors="replace").splitlines()[-15:] if out.exists() else []
            print("\n".join(tail), file=sys.stderr)
            print(f"bench_nogps: {exc}", file=sys.stderr)
            return 1
    print(json.dumps({k: v for k, v in res.items() if k != "drift"}, indent=1))
    if ns.plot is not None:
        plot_drift(res, ns.plot)
    if ns.json is not None:
        ns.json.write_text(json.dumps(res, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
