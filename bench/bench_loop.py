"""Benchmark of the running stack: setpoint rate and jitter, goal-to-setpoint latency.

    python bench/bench_loop.py [--goals N] [--size 100]

Starts router, planner, estimator, controller and simulator as processes on free loopback
ports (the SITL harness), on a ``--size`` x ``--size`` map with 20 % random obstacle blocks,
then:

* setpoint rate: the controller stamps every Setpoint with the time it sent it; over a
  mission the intervals between consecutive stamps give the rate, the median and the 99th
  percentile (targets: >= 20 Hz, p99 <= 2 x median);
* latency: for each of ``--goals`` goals, the time from the goal ``put`` to the stamp of the
  first compensated Setpoint of that goal (target <= 100 ms on a 100 x 100 map). Both clocks
  are this machine's.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from services.planner import plan
from tests.support.harness import Stack, wait_for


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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--goals", type=int, default=10)
    ap.add_argument("--size", type=int, default=100)
    ap.add_argument("--seed", type=int, default=3)
    ns = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-loop-"))
    occ = make_map(ns.size, ns.seed, tmp / "map.npy")
    n = ns.size
    start, far = (3, 3), (n - 4, n - 4)
    assert plan(occ, start, far).reached
    (tmp / "bench.toml").write_text(
        '[map]\nfile = "map.npy"\ncell_size = 1.0\n\n[vehicle]\nstart = [3.0, 3.0]\nspeed = 1.0\n'
        'max_speed = 2.0\n\n[current]\nmodel = "uniform"\nspeed = 0.5\ndirection_deg = 135.0\n')
    st = Stack(tmp, tmp / "bench.toml")
    lat: list[float] = []
    try:
        st.start_all()
        st.connect()
        st.wait_alive()
        st.wait_nav()
        wait_for(lambda: st.rec.snapshot("current") and st.rec.snapshot("current")[-1].valid
                 and max(st.rec.snapshot("current")[-1].sigma) < 0.05, 30, "current estimate")
        rng = np.random.default_rng(ns.seed)
        free = np.argwhere(~occ)
        for i in range(ns.goals):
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
        # a 30 s stretch of steady following for the rate
        t0 = time.time()
        st.send_goal([float(x) for x in far], "bench-rate")
        wait_for(lambda: time.time() - t0 > 30, 40, "30 s of following", period=0.2)
        stamps = sorted(sp.stamp for _, sp in st.rec.snapshot("setpoints")
                        if sp.goal_id == "bench-rate" and sp.stamp > t0 + 1)
    finally:
        st.close()
        st.stop_all()
    d = np.diff(stamps) * 1e3
    med, p99 = float(np.median(d)), float(np.percentile(d, 99))
    print(f"map {n}x{n}, {len(stamps)} setpoints over {stamps[-1] - stamps[0]:.1f} s")
    print(f"setpoint rate      {1e3 / float(np.mean(d)):6.2f} Hz (target >= 20)")
    print(f"interval median    {med:6.2f} ms, p99 {p99:6.2f} ms, max {float(d.max()):6.2f} ms "
          f"(p99/median {p99 / med:.2f}, target <= 2)")
    print(f"goal -> first compensated setpoint over {len(lat)} goals: median "
          f"{statistics.median(lat):6.1f} ms, max {max(lat):6.1f} ms (target <= 100)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
