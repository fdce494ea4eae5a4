"""The current from the DVL's water track against the current from the thrust model, on the same flights.

    python bench/bench_water_track.py [--vehicles sim,ardusub-json] [--cases nominal,drag_plus30]
                                      [--currents uniform] [--json OUT]

Per row, the demo mission of bench/bench_mismatch.py (the whole stack as processes, the estimator at 5 Hz)
with the simulated DVL A50 in water-track mode (``[sim] dvl_port``, ``dvl_water_tracking``, a seafloor
30 m down): the estimator takes the water velocity from the water track (its status says so). The same
flight's NavStates (motor PWMs, attitude, velocity over ground) are then replayed through a second
estimator with no DVL (:class:`services.estimator.service.EstimatorService`, no bus: the thrust model is
its source), estimating at the same 5 Hz. Both against the true current (``uuv/{v}/sim/truth``) over the
flight: mean and largest error, 2-sigma coverage per axis. Issue targets: the water track within
0.05 m/s, the thrust model within 0.1 m/s (window mean). docs/dvl.md, "Water track against the thrust
model", has the numbers.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.bench_mismatch import GOAL, Errors, estimate_errors, scenario, stack  # noqa: E402
from bench.support.harness import ardusub_binary, to_local, wait_for  # noqa: E402
from bench.support.vehicle_missions import fly_measured  # noqa: E402
from protocol import keys  # noqa: E402
from protocol.bus import BusConfig, Inbound  # noqa: E402
from protocol.codec import encode  # noqa: E402
from protocol.messages import CurrentEstimate, NavState  # noqa: E402
from protocol.net import free_port  # noqa: E402
from services.estimator import thrust_model as tm  # noqa: E402
from services.estimator.service import EstimatorConfig, EstimatorService  # noqa: E402

RATE = 5.0  # [Hz] of both estimators


@dataclass(frozen=True, slots=True)
class Row:
    vehicle: str
    case: str
    current: str
    outcome: str
    time_s: float
    water_from: dict[str, int]  # the live estimator's water_velocity_sources at the end
    water_track: Errors  # the live estimator (the DVL's water track)
    thrust_model: Errors  # the same NavStates replayed through an estimator without the DVL


class _NoBus:
    """What EstimatorService needs of a bus when it is only fed (no Zenoh: a replay)."""

    vehicle, service, dropped = "replay", "estimator", 0

    def event(self, *_a: object, **_kw: object) -> None:
        pass

    def uptime(self) -> float:
        return 0.0


def replay_thrust_model(navs: list[NavState], ndim: int = 2) -> list[CurrentEstimate]:
    """The estimates an estimator without a DVL (the thrust model its source) makes of ``navs``, at
    :data:`RATE` on their stamps."""
    cfg = EstimatorConfig(bus=BusConfig(), vehicle="replay", ndim=ndim, rate=RATE, semantics="over_ground")
    svc = EstimatorService(_NoBus(), cfg, tm.load(str(tm.DEFAULT_MODEL)))  # type: ignore[arg-type]
    out: list[CurrentEstimate] = []
    next_t = None
    for nav in sorted(navs, key=lambda n: n.stamp):
        svc.handle(Inbound("nav", encode(nav), keys.nav("replay"), nav.stamp))
        if next_t is None or nav.stamp >= next_t - 1e-6:
            out.append(svc.estimate(nav.stamp))
            next_t = (nav.stamp if next_t is None else max(next_t, nav.stamp - 1.0 / RATE)) + 1.0 / RATE
    return out


def measure(tmp: Path, case: str, current: str, vehicle: str, timeout: float) -> Row:
    sim = f"seafloor_depth = 30.0\ndvl_port = {free_port()}\ndvl_water_tracking = true\n"
    extra = {"estimator": ["--semantics", "over_ground", "--rate", str(RATE)]}
    with stack(tmp, scenario(tmp, case, current, sim=sim), vehicle, extra) as st:
        st.start("dvl")  # the harness starts the DVL client on request (the launcher always does)

        def from_water_track() -> bool:
            st_ = st.query_status("estimator")
            return st_ is not None and st_.details.get("water_velocity_from") == "dvl_water_track"
        wait_for(from_water_track, 30.0, "the estimator on the DVL's water track")
        t_settle = time.time() + 10.0
        wait_for(lambda: time.time() >= t_settle, 11.0, "ten seconds of water track")
        t0 = time.time()
        f = fly_measured(st, "mission", to_local(st, GOAL), timeout=timeout)
        t1 = t0 + f.time_s
        status = st.query_status("estimator")
        water_from = dict(status.details.get("water_velocity_sources", {})) if status is not None else {}
        truth, navs, live = st.rec.snapshot("truth"), st.rec.snapshot("nav"), st.rec.snapshot("current")
        st.stop("dvl")
    replay = replay_thrust_model(navs)
    return Row(vehicle, case, current, f.outcome, f.time_s, water_from,
               estimate_errors(live, truth, t0, t1), estimate_errors(replay, truth, t0, t1))


def table(rows: list[Row]) -> str:
    out = ["| vehicle | mismatch | current | arrived | water track: error mean / max [m/s] | 2σ x / y "
           "| thrust model (same flight): error mean / max [m/s] | 2σ x / y |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        w, t = r.water_track, r.thrust_model
        arrived = "yes" if r.outcome == "reached" else r.outcome
        out.append(f"| {r.vehicle} | {r.case} | {r.current} | {arrived} "
                   f"| {w.mean:.3f} / {w.max:.3f} | {w.coverage[0]:.0%} / {w.coverage[1]:.0%} ({w.samples}) "
                   f"| {t.mean:.3f} / {t.max:.3f} | {t.coverage[0]:.0%} / {t.coverage[1]:.0%} "
                   f"({t.samples}) |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--vehicles", default="sim", help="sim, ardusub-json ($ARDUSUB_SITL)")
    p.add_argument("--cases", default="nominal,drag_plus30")
    p.add_argument("--currents", default="uniform")
    p.add_argument("--json", type=Path, default=None)
    ns = p.parse_args(argv)
    rows: list[Row] = []
    with tempfile.TemporaryDirectory() as d:
        for vehicle in ns.vehicles.split(","):
            if vehicle.startswith("ardusub") and ardusub_binary() is None:
                print(f"{vehicle}: skipped ($ARDUSUB_SITL is not set)", flush=True)
                continue
            for case in ns.cases.split(","):
                for current in ns.currents.split(","):
                    tmp = Path(d) / f"{vehicle}-{case}-{current}"
                    tmp.mkdir()
                    r = measure(tmp, case, current, vehicle, 90.0 if vehicle == "sim" else 150.0)
                    rows.append(r)
                    print(f"{vehicle} {case} {current}: {r.outcome} in {r.time_s:.1f} s; water track "
                          f"{r.water_track.mean:.3f} / {r.water_track.max:.3f} m/s, thrust model "
                          f"{r.thrust_model.mean:.3f} / {r.thrust_model.max:.3f} m/s; sources {r.water_from}",
                          flush=True)
    print(table(rows))
    if ns.json is not None:
        ns.json.write_text(json.dumps([asdict(r) for r in rows], indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
