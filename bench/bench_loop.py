"""Benchmark of the running stack: setpoint rate and jitter, goal-to-setpoint latency, and the CPU and
memory of each process during the mission.

    python bench/bench_loop.py [--goals N] [--size 100] [--rate-s 30]

Starts router, planner, estimator, controller and simulator as processes on free loopback
ports (the SITL harness), on a ``--size`` x ``--size`` map with 20 % random obstacle blocks, the
simulated vehicle pinned to ``velocity_semantics = "water_relative"`` and the controller to
``--velocity-semantics water_relative`` (CBNNP), a 0.5 m/s current towards 135 deg, then:

* latency: for each of ``--goals`` goals, the time from the goal ``put`` to the stamp of the
  first compensated Setpoint of that goal (target <= 50 ms on a 100 x 100 map, first goal of a boot
  included). Both clocks are this machine's;
* setpoint rate: the controller stamps every Setpoint with the time it sent it; over ``--rate-s``
  seconds of following one goal the intervals between consecutive stamps give the rate, the median
  and the 99th percentile (targets: >= 20 Hz to 0.1 %, i.e. >= 19.98 Hz, p99 <= 2 x median);
* CPU and memory: /proc/<pid>/stat (utime + stime) and /proc/<pid>/status (VmRSS) of every process,
  sampled every 0.25 s from the first goal to the end of the rate stretch: mean CPU [% of one core]
  and peak RSS [MiB] per process.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.report import ProcSampler, Row, clock_ticks, rows_table
from bench.support.harness import Stack, wait_for
from services.planner import plan

NAME = "loop"
PROCESSES = ("router", "planner", "estimator", "controller", "sim")


def make_map(n: int, seed: int, path: Path) -> np.ndarray:
    rng = np.random.default_rng(seed)
    occ = np.zeros((n, n), dtype=bool)
    for _ in range(int(0.2 * n * n / 9)):  # 3 x 3 blocks, about 20 % cover with overlaps
        x, y = rng.integers(0, n - 3, size=2)
        occ[x:x + 3, y:y + 3] = True
    occ[:8, :8] = False
    occ[-8:, -8:] = False
    np.save(path, occ)
    return occ


def run(goals: int = 10, size: int = 100, seed: int = 3, rate_s: float = 30.0,
        log: Callable[[str], None] = print) -> list[Row]:
    tmp = Path(tempfile.mkdtemp(prefix="bench-loop-"))
    occ = make_map(size, seed, tmp / "map.npy")
    n = size
    start, far = (3, 3), (n - 4, n - 4)
    assert plan(occ, start, far).reached
    (tmp / "bench.toml").write_text(
        '[map]\nfile = "map.npy"\ncell_size = 1.0\n\n[vehicle]\nstart = [3.0, 3.0]\nspeed = 1.0\n'
        'max_speed = 2.0\nvelocity_semantics = "water_relative"\n\n'
        '[current]\nmodel = "uniform"\nspeed = 0.5\ndirection_deg = 135.0\n')
    st = Stack(tmp, tmp / "bench.toml")
    st.extra["controller"] = ["--velocity-semantics", "water_relative"]
    st.extra["estimator"] = ["--semantics", "water_relative"]
    lat: list[float] = []
    try:
        st.start_all()
        st.connect()
        st.wait_alive()
        st.wait_nav()
        wait_for(lambda: st.rec.snapshot("current") and st.rec.snapshot("current")[-1].valid
                 and max(st.rec.snapshot("current")[-1].filter_sigma) < 0.05, 30, "current estimate")
        rng = np.random.default_rng(seed)
        free = np.argwhere(~occ)
        with ProcSampler({p: st.pid(p) for p in PROCESSES}) as sampler:
            for i in range(goals):
                gid = f"bench-{i}"
                cell = free[rng.integers(len(free))]
                while not plan(occ, start, tuple(cell)).reached:
                    cell = free[rng.integers(len(free))]
                t_put = time.time()
                st.send_goal([float(c) for c in cell], gid)

                def first(gid: str = gid):
                    return next((sp for _, sp in st.rec.snapshot("setpoints") if sp.goal_id == gid), None)
                sp = wait_for(first, 10, f"first setpoint of {gid}", period=0.001)
                lat.append((sp.stamp - t_put) * 1e3)
            # a stretch of steady following for the rate
            t0 = time.time()
            st.send_goal([float(x) for x in far], "bench-rate")
            wait_for(lambda: time.time() - t0 > rate_s, rate_s + 10, f"{rate_s:g} s of following", period=0.2)
        stamps = sorted(sp.stamp for _, sp in st.rec.snapshot("setpoints")
                        if sp.goal_id == "bench-rate" and sp.stamp > t0 + 1)
    finally:
        st.close()
        st.stop_all()
    d = np.diff(stamps) * 1e3
    med, p99 = float(np.median(d)), float(np.percentile(d, 99))
    log(f"map {n}x{n}, {len(stamps)} setpoints over {stamps[-1] - stamps[0]:.1f} s")
    rows = [
        # the loop's nominal 20 Hz less 0.1 %: a mean over a stretch of stamps is 20 Hz to within the
        # stamps' jitter (the last one 1 ms late reads 19.9993 Hz over 30 s)
        Row(NAME, f"setpoint rate (running stack, {n}x{n} map)", 1e3 / float(np.mean(d)), "Hz", ">= 19.98",
            note="20 Hz nominal, less 0.1 % for the stamps' jitter over the stretch"),
        Row(NAME, "setpoint interval median", med, "ms"),
        Row(NAME, "setpoint interval p99", p99, "ms", note=f"max {float(d.max()):.1f} ms"),
        Row(NAME, "setpoint interval p99 / median", p99 / med, "", "<= 2"),
        Row(NAME, f"goal put -> first compensated setpoint, median of {len(lat)} goals",
            statistics.median(lat), "ms", "<= 50"),
        Row(NAME, "goal put -> first compensated setpoint, max", max(lat), "ms", "<= 50",
            note=f"goal {int(np.argmax(lat)) + 1} of {len(lat)}"),
    ]
    hz = clock_ticks()
    for p in PROCESSES:
        u = sampler.usage[p]
        rows.append(Row(NAME, f"{p}: mean CPU during the mission", u.cpu_percent(hz), "% of a core",
                        note=f"{u.t1 - u.t0:.0f} s"))
        rows.append(Row(NAME, f"{p}: peak RSS during the mission", u.peak_rss_kib / 1024, "MiB"))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--goals", type=int, default=10)
    ap.add_argument("--size", type=int, default=100)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--rate-s", type=float, default=30.0, help="seconds of following for the rate")
    ns = ap.parse_args()
    print(rows_table(run(ns.goals, ns.size, ns.seed, ns.rate_s)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
