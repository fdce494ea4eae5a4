"""The drag refined online from the DVL's water track, on a vehicle that is not its model, on the project's
simulator (the real router, planner, estimator, controller, DVL client and ``python -m sim`` processes).

    .venv/bin/python bench/bench_drag_fit.py [--cases drag_plus30,drag_minus30] [--currents uniform]
                                             [--modes nominal,fitted] [--hold 15] [--json FILE]
                                             [--estimator "OPTIONS"]

Per case (scenarios/vehicles/*.toml), current (bench/bench_mismatch.py's) and mode, bench_mismatch's demo
mission with the simulated A50 configured to water-track (the seafloor 30 m down): the stack engaged at
the start and holding station there for ``--hold`` seconds, the demo mission flown out to (26, 26) m,
then back to the start, where the vehicle holds station for 15 s. ``nominal``: the DVL client is never
started (the thrust model's nominal drag throughout); ``fitted``: the DVL client runs from the hold's start
to the far end (the estimator refines the drag: the time from its start to status ``drag_fit`` ``in_use``
on both horizontal axes is measured, the fit's status traced) and is stopped by its pid there, 8 s before
the return (the thrust model with the fitted drag). Measured over the return flight as bench_mismatch
does over its flight: the estimate's error against the true current (mean, max), its sigma and 2-sigma
coverage per axis; and the thrust model's error over the last 8 s of the final hold.
docs/currents.md ("Refining the drag online") has a run's table.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.bench_mismatch import GOAL, START, estimate_errors, scenario  # noqa: E402
from bench.support.harness import running, to_local, wait_for  # noqa: E402
from bench.support.vehicle_missions import fly_measured  # noqa: E402
from protocol.net import free_port  # noqa: E402

MODES = ("nominal", "fitted")


def errors(st, t0: float, t1: float, source: str) -> list[float]:
    """|estimate - true current| [m/s] of the valid estimates from ``source`` stamped in [t0, t1]."""
    truth = st.rec.snapshot("truth")
    out = []
    for c in st.rec.snapshot("current"):
        if t0 <= c.stamp <= t1 and c.valid and c.source == source and truth:
            true = min(truth, key=lambda t: abs(t.stamp - c.stamp)).current
            out.append(math.dist(c.velocity[:2], true[:2]))
    return out


@dataclass(frozen=True, slots=True)
class Result:
    case: str
    current: str
    mode: str
    to_in_use_s: float  # DVL client started -> drag_fit in use on both horizontal axes [s] (fitted)
    k: tuple[float, ...]  # the fitted drag at the mission's start [N/(m/s)^2]
    model_k: tuple[float, ...]
    hold_err: float  # median thrust-model error over the end of the final hold [m/s]
    offset: tuple[float | None, ...]  # the joint fit's constant force per axis [N]
    outcome: str
    time_s: float
    err_mean: float  # over the flight [m/s]
    err_max: float
    sigma_mean: float
    coverage: tuple[float, ...]
    samples: int


def measure(tmp: Path, case: str, current: str, mode: str, hold: float = 15.0,
            estimator: tuple[str, ...] = ()) -> Result:
    sc = scenario(tmp, case, current)
    dvl = f"[sim]\nseafloor_depth = 30.0\ndvl_port = {free_port()}\ndvl_water_tracking = true\n"
    sc.write_text(sc.read_text().replace("[sim]\n", dvl))
    extra = {"estimator": ["--semantics", "over_ground", "--rate", "5", *estimator]}
    with running(tmp, sc, extra=extra) as st:
        st.wait_vehicle_ready()
        st.send_goal(START, "hold")
        t_hold = time.time()
        wait_for(lambda: any(c.valid for c in st.rec.snapshot("current")), 30.0, "an estimate")

        def fit() -> dict:
            s = st.query_status("estimator", timeout=2.0)
            assert s is not None
            return s.details["drag_fit"]
        to_in_use, in_use, trace = math.nan, [False], []
        if mode == "fitted":
            st.start("dvl")
        try:
            t_dvl = time.time()

            def watch() -> bool:  # polled while the vehicle holds
                if mode == "fitted" and not in_use[0] and fit()["state"][:2] == ["in_use", "in_use"]:
                    in_use[0] = True
                    nonlocal to_in_use
                    to_in_use = time.time() - t_dvl
                return time.time() > t_hold + hold

            def watch_flight() -> None:  # in a thread while the vehicle flies out
                while mode == "fitted" and not done.is_set():
                    d = fit()
                    trace.append({"t": round(time.time() - t_dvl, 1), **{k: d[k] for k in (
                        "state", "samples", "spread", "rel_se", "offset", "refused")}})
                    if not in_use[0] and d["state"][:2] == ["in_use", "in_use"]:
                        in_use[0] = True
                        nonlocal to_in_use
                        to_in_use = time.time() - t_dvl
                    done.wait(1.0)
            wait_for(watch, hold + 10.0, "the hold", period=0.5)
            done = threading.Event()
            th = threading.Thread(target=watch_flight, daemon=True)
            th.start()
            try:
                out = fly_measured(st, "out", to_local(st, GOAL), timeout=90.0)
            finally:
                done.set()
                th.join()
        finally:
            st.stop("dvl")
        # the source changes while the vehicle holds at the far end, not in the turn
        t_far = time.time()
        wait_for(lambda: time.time() > t_far + 8.0, 20.0, "the hold at the far end")
        d = fit()
        t0 = time.time()
        f = fly_measured(st, "back", to_local(st, START), timeout=90.0)
        t1 = t0 + f.time_s
        wait_for(lambda: time.time() > t1 + 15.0, 25.0, "the final hold")
        hold_errs = errors(st, t1 + 7.0, t1 + 15.0, "thrust_model")
        valid = [c for c in st.rec.snapshot("current") if c.valid]
        e = estimate_errors(valid, st.rec.snapshot("truth"), t0, t1)
    assert out.outcome == "reached", out
    for row in trace:
        print("  drag_fit", row, flush=True)
    return Result(case=case, current=current, mode=mode, to_in_use_s=to_in_use, k=tuple(d["k"]),
                  model_k=tuple(d["model_k"]), offset=tuple(d["offset"]),
                  hold_err=statistics.median(hold_errs) if hold_errs else math.nan, outcome=f.outcome,
                  time_s=f.time_s, err_mean=e.mean, err_max=e.max, sigma_mean=e.sigma_mean,
                  coverage=e.coverage, samples=e.samples)


def table(results: list[Result]) -> str:
    rows = ["| mismatch | current | mode | in use after [s] | k forward, right [N/(m/s)^2] "
            "| hold error [m/s] | arrived | time [s] | flight error mean / max [m/s] | mean sigma [m/s] "
            "| 2-sigma coverage x / y |",
            "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        rows.append(f"| {r.case} | {r.current} | {r.mode} | "
                    f"{'—' if math.isnan(r.to_in_use_s) else f'{r.to_in_use_s:.1f}'} | "
                    f"{r.k[0]:.1f}, {r.k[1]:.1f} | {r.hold_err:.3f} | "
                    f"{'yes' if r.outcome == 'reached' else r.outcome} | {r.time_s:.1f} | "
                    f"{r.err_mean:.3f} / {r.err_max:.3f} | {r.sigma_mean:.3f} | "
                    f"{r.coverage[0]:.0%} / {r.coverage[1]:.0%} ({r.samples}) |")
    return "\n".join(rows)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", default="drag_plus30,drag_minus30")
    p.add_argument("--currents", default="uniform")
    p.add_argument("--modes", default=",".join(MODES))
    p.add_argument("--hold", type=float, default=15.0, help="seconds held at the start (default %(default)s)")
    p.add_argument("--json", type=Path)
    p.add_argument("--estimator", default="",
                   help="more estimator options (default none: the estimator's defaults)")
    args = p.parse_args()
    results = []
    with tempfile.TemporaryDirectory() as d:
        for cur in args.currents.split(","):
            for case in args.cases.split(","):
                for mode in args.modes.split(","):
                    tmp = Path(d) / f"{case}-{cur}-{mode}"
                    tmp.mkdir()
                    r = measure(tmp, case, cur, mode, hold=args.hold, estimator=tuple(args.estimator.split()))
                    results.append(r)
                    print(f"{case:13} {cur:13} {mode:8}: in use after {r.to_in_use_s:.1f} s, k {r.k[:2]}, "
                          f"hold error {r.hold_err:.3f}, {r.outcome} in {r.time_s:.1f} s, flight error "
                          f"{r.err_mean:.3f} / {r.err_max:.3f}, sigma {r.sigma_mean:.3f}, coverage "
                          f"{r.coverage[0]:.0%} / {r.coverage[1]:.0%} of {r.samples}", flush=True)
    print(table(results))
    if args.json:
        args.json.write_text(json.dumps([asdict(r) for r in results], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
