"""A vehicle that is not its model: the current estimate and the tracking under each mismatch case, on
the project's simulator (the real router, planner, estimator, controller and ``python -m sim`` processes).

    .venv/bin/python bench/bench_mismatch.py [--cases nominal,drag_plus30,...]
                                             [--currents uniform,gauss_markov] [--json FILE]
                                             [--estimator "OPTIONS"]

Per case (scenarios/vehicles/*.toml as ``[vehicle] hydro``; the stack's models stay nominal) and current
(``uniform``: 0.4 m/s towards 135 deg; ``gauss_markov``: mean 0.5 m/s towards 135 deg, sigma 0.1 m/s,
tau 30 s), the demo mission (30 x 30 m, five blocks, (3, 3) -> (26, 26) m at 1 m/s): a fresh stack, the
estimator at 5 Hz (``--semantics over_ground``), the goal sent once the estimate has settled (or after
20 s anyway), with ``--estimator`` options (default none: the estimator reports the thrust model's
systematic error by default; :data:`FILTER_ONLY` turns it off). Measured during the flight: the
estimate's error against the true current (window mean and max), its sigma coverage (the fraction of
the 5 Hz estimates with ``|error| <= 2 sigma``, per axis; the target is >= 95 %), the largest true
cross-track, the arrival and the flight time. docs/currents.md
("Measured") has a run's table.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.support.harness import (  # noqa: E402
    Stack,
    ardusub_binary,
    engage_at_start,
    running,
    to_local,
    wait_for,
)
from bench.support.vehicle_missions import fly_measured  # noqa: E402
from protocol.messages import CurrentEstimate, Truth  # noqa: E402

CASES = ("nominal", "drag_plus30", "drag_minus30", "thruster80", "tether5n")
CURRENTS = {
    "still": 'model = "uniform"\nspeed = 0.0\n',
    "uniform": 'model = "uniform"\nspeed = 0.4\ndirection_deg = 135.0\n',
    "double_gyre": 'model = "double_gyre"\nspeed = 0.6\n',  # scaled to the map, peak 0.6 m/s
    "gauss_markov": ('model = "gauss_markov"\nspeed = 0.5\ndirection_deg = 135.0\nsigma = 0.1\n'
                     "tau_s = 30.0\nseed = 1\n"),
}
START, GOAL = [3.0, 3.0], [26.0, 26.0]
#: the estimator's options that turn the thrust model's systematic error off (the sigma is the filter's)
FILTER_ONLY = "--force-rel-sigma 0 --force-sigma 0 --thruster-rel-sigma 0"


def scenario(tmp: Path, case: str, current: str, sim: str = "") -> Path:
    """The demo mission's scenario for ``case`` in ``current``; ``sim``: more ``[sim]`` lines."""
    path = tmp / f"{case}-{current}.toml"
    path.write_text("\n".join([
        "[map]", f'file = "{ROOT / "maps" / "demo.npy"}"', "cell_size = 1.0", "",
        "[vehicle]", f"start = {START}", "speed = 1.0", "max_speed = 2.0",
        'velocity_semantics = "over_ground"',
        f'hydro = "{ROOT / "scenarios" / "vehicles" / (case + ".toml")}"', "",
        "[current]", CURRENTS[current], "[sim]", "ekf_delay_s = 1.0", sim, ""]), encoding="utf-8")
    return path


class Errors(NamedTuple):
    """Estimates against the true current in a time window: mean and largest |error| [m/s], the
    fraction within 2 sigma per axis, the mean reported sigma (largest axis) [m/s], how many."""

    mean: float
    max: float
    coverage: tuple[float, ...]
    sigma_mean: float
    samples: int


def estimate_errors(ests: Sequence[CurrentEstimate], truth: Sequence[Truth], t0: float, t1: float) -> Errors:
    """Every estimate stamped in [t0, t1] against the Truth nearest in time (horizontal axes)."""
    errs: list[float] = []
    cover: list[list[bool]] = [[], []]
    sig: list[float] = []
    for est in ests:
        if not t0 <= est.stamp <= t1 or not truth:
            continue
        true = min(truth, key=lambda t: abs(t.stamp - est.stamp)).current
        e = [est.velocity[i] - true[i] for i in range(2)]
        errs.append(math.hypot(*e))
        for i in range(2):
            cover[i].append(abs(e[i]) <= 2.0 * est.sigma[i])
        sig.append(max(est.sigma[:2]))
    n = len(errs)
    return Errors(sum(errs) / n if n else math.nan, max(errs, default=math.nan),
                  tuple(sum(c) / len(c) if c else math.nan for c in cover),
                  sum(sig) / n if n else math.nan, n)


@dataclass(frozen=True, slots=True)
class Result:
    vehicle: str  # VEHICLES
    case: str
    current: str
    outcome: str
    time_s: float  # goal sent -> reached [s]
    max_xtrack_m: float  # true track against the plan in force [m]
    collided: bool
    err_mean: float  # mean |estimate - truth| over the flight [m/s]
    err_max: float  # largest |estimate - truth| [m/s]
    coverage: tuple[float, ...]  # per axis: fraction of estimates with |error| <= 2 sigma
    sigma_mean: float  # mean reported 1-sigma (largest axis) [m/s]
    samples: int  # estimates in the window


#: the vehicles: the project's simulator, ArduSub SITL on the project's physics (JSON backend), on its own
VEHICLES = ("sim", "ardusub-json", "ardusub-sitl")


@contextlib.contextmanager
def stack(tmp: Path, scen: Path, vehicle: str, extra: dict[str, list[str]]) -> Iterator[Stack]:
    """The stack on ``vehicle`` (VEHICLES), engaged by a hold goal at the start (as deploy.launch does,
    so that the estimator sees the thrust); every process stopped by pid on exit."""
    if vehicle == "sim":
        with running(tmp, scen, extra=extra) as st:
            st.wait_vehicle_ready()
            st.send_goal(START, "hold")
            yield st
        return
    if vehicle not in VEHICLES:
        raise ValueError(f"vehicle must be one of {', '.join(VEHICLES)}, got {vehicle!r}")
    st = Stack(tmp, scen, sitl="ardusub", ardusub=ardusub_binary(), physics=vehicle.split("-")[1])
    st.extra.update(extra)
    st.extra.setdefault("controller", []).extend(["--velocity-semantics", "over_ground"])
    try:
        st.start_all()
        st.connect()
        st.wait_alive(timeout=60)
        engage_at_start(st)  # GUIDED is refused for ~40 s after boot
        yield st
    finally:
        st.close()
        st.stop_all()


def measure(tmp: Path, case: str, current: str, settle_s: float = 20.0, timeout: float = 90.0,
            estimator: tuple[str, ...] = (), vehicle: str = "sim") -> Result:
    """One mission of ``case`` in ``current`` on ``vehicle`` (VEHICLES), measured (module docstring)."""
    extra = {"estimator": ["--semantics", "over_ground", "--rate", "5", *estimator]}
    with stack(tmp, scenario(tmp, case, current), vehicle, extra) as st:
        t_hold = time.time()

        def settled() -> bool:
            cur, truth = st.rec.snapshot("current"), st.rec.snapshot("truth")
            if not cur or not truth or time.time() < t_hold + 5.0:
                return False
            return math.dist(cur[-1].velocity[:2], truth[-1].current[:2]) <= 0.05
        try:
            wait_for(settled, settle_s, "the estimate to settle")
        except AssertionError:
            pass  # flown anyway: the error is what this measures
        t0 = time.time()
        f = fly_measured(st, "mission", to_local(st, GOAL), timeout=timeout)
        e = estimate_errors(st.rec.snapshot("current"), st.rec.snapshot("truth"), t0, t0 + f.time_s)
    return Result(vehicle=vehicle, case=case, current=current, outcome=f.outcome, time_s=f.time_s,
                  max_xtrack_m=f.max_xtrack_m, collided=f.collided, err_mean=e.mean, err_max=e.max,
                  coverage=e.coverage, sigma_mean=e.sigma_mean, samples=e.samples)


def table(results: list[Result]) -> str:
    rows = ["| vehicle | physics | current | mismatch | arrived | time [s] | max cross-track [m] "
            "| estimate error mean / max [m/s] | mean sigma [m/s] | 2-sigma coverage x / y |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        veh, _, phys = r.vehicle.partition("-")
        name = 'emulator' if veh == 'sim' else veh
        rows.append(f"| {name} | {phys or 'sim.hydro'} | {r.current} | {r.case} "
                    f"| {'yes' if r.outcome == 'reached' else r.outcome}"
                    f"{', collision' if r.collided else ''} | {r.time_s:.1f} | {r.max_xtrack_m:.3f} | "
                    f"{r.err_mean:.3f} / {r.err_max:.3f} | {r.sigma_mean:.3f} | "
                    f"{r.coverage[0]:.0%} / {r.coverage[1]:.0%} ({r.samples}) |")
    return "\n".join(rows)


#: the table of ``python -m bench`` (``mismatch``): (vehicle, mismatch case, current). SITL's own physics
#: (ardusub-sitl) has SITL's body and a uniform current only (SIM_WIND): nominal, still and uniform.
MATRIX: tuple[tuple[str, str, str], ...] = (
    *((v, c, cur) for v in ("sim", "ardusub-json") for cur in ("gauss_markov", "double_gyre")
      for c in ("nominal", "drag_plus30", "tether5n")),
    ("ardusub-sitl", "nominal", "still"), ("ardusub-sitl", "nominal", "uniform"),
)


def valid(vehicle: str, case: str, current: str) -> bool:
    """Whether the row can be flown: SITL's own physics has neither a vehicle file nor a non-uniform
    current."""
    return vehicle != "ardusub-sitl" or (case == "nominal" and current in ("still", "uniform"))


def run(rows: list[tuple[str, str, str]], log: Callable[[str], None] = print,
        estimator: tuple[str, ...] = ()) -> tuple[list[Result], list[str]]:
    """Each row measured in a fresh stack; ArduSub rows skipped (a note) without $ARDUSUB_SITL."""
    results: list[Result] = []
    notes: list[str] = []
    have_sitl = ardusub_binary() is not None
    with tempfile.TemporaryDirectory() as d:
        for vehicle, case, current in rows:
            if not valid(vehicle, case, current):
                notes.append(f"{vehicle} {case} {current}: not flown (SITL's own physics: nominal, uniform)")
                continue
            if vehicle.startswith("ardusub") and not have_sitl:
                notes.append(f"{vehicle} {case} {current}: skipped ($ARDUSUB_SITL is not set)")
                continue
            tmp = Path(d) / f"{vehicle}-{case}-{current}"
            tmp.mkdir()
            timeout = 90.0 if vehicle == "sim" else 150.0
            r = measure(tmp, case, current, estimator=estimator, vehicle=vehicle, timeout=timeout)
            results.append(r)
            log(f"{vehicle:13} {case:13} {current:13}: {r.outcome} in {r.time_s:.1f} s, "
                f"cross-track {r.max_xtrack_m:.3f} m, "
                f"error {r.err_mean:.3f} / {r.err_max:.3f} m/s, sigma {r.sigma_mean:.3f}, coverage "
                f"{r.coverage[0]:.0%} / {r.coverage[1]:.0%} of {r.samples}")
    return results, notes


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cases", default=",".join(CASES))
    p.add_argument("--currents", default="uniform,gauss_markov")
    p.add_argument("--vehicles", default="sim",
                   help=f"among {', '.join(VEHICLES)} (ardusub-*: $ARDUSUB_SITL)")
    p.add_argument("--matrix", action="store_true", help="the rows of python -m bench's table (MATRIX)")
    p.add_argument("--json", type=Path)
    p.add_argument("--estimator", default="",
                   help=f"more estimator options (default none; {FILTER_ONLY!r}: the filter's sigma only)")
    args = p.parse_args()
    rows = list(MATRIX) if args.matrix else [
        (v, c, cur) for cur in args.currents.split(",") for c in args.cases.split(",")
        for v in args.vehicles.split(",")]
    results, notes = run(rows, log=lambda s: print(s, flush=True), estimator=tuple(args.estimator.split()))
    print(table(results))
    for n in notes:
        print(n)
    if args.json:
        args.json.write_text(json.dumps([asdict(r) for r in results], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
