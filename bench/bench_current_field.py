"""Benchmark: planning a time goal in a CurrentField against the uniform estimate (docs/planner.md, "A current
field").

    python bench/bench_current_field.py [--repeats N] [--quick]

Through the planner's core (``MissionPlanner``, the service's code without Zenoh): a double gyre (Shadden et
al. 2005, scaled to the map, ``bench_time_field.gyre_field``) as a CurrentField on the map's own cells and on
a grid of twice the spacing; per map: the message's decode and validation (msgpack bytes -> CurrentField),
its resampling onto the map (``handle_field``), and a time goal's first plan (``handle_goal``'s
``planning_ms``: the field's solve and climb) in the field and in a uniform estimate of 0.5 m/s; medians of
the repeats after a warm-up. Maps: the demo's (scenarios/demo.toml, 30 x 30, start to goal) and 1000^2
with 20 % random obstacles (seed 0), corner to corner. Then over the bus (:func:`bus_rows`: a router and the
planner as processes on the 1000^2 map): from the put of the field to the planner's ``current_field`` event,
and a time goal's ``Plan.planning_ms`` with the field and with the uniform estimate.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.bench_time_field import gyre_field, make_map
from bench.report import Row, repeats_main
from protocol.codec import decode, encode
from protocol.messages import FIELD_MAX_PAYLOAD, CurrentEstimate, CurrentField, Goal, NavState, Plan
from protocol.scenario import load_scenario
from services.planner.mission import MissionPlanner, PlannerSettings

NAME = "current_field"
ROOT = Path(__file__).resolve().parents[1]


def median_s(fn: Callable[[], float | None], repeats: int) -> float:
    """Median of ``fn``'s own figure [s] (or of its wall time when it returns None), after a warm-up."""
    fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        v = fn()
        out.append(time.perf_counter() - t0 if v is None else v)
    return statistics.median(out)


def gyre_nodes(shape: tuple[int, ...], step: float, peak: float = 0.5) -> tuple[np.ndarray, float]:
    """The double gyre of ``bench_time_field.gyre_field`` (laid on the map's extent) sampled on nodes ``step``
    [m] apart from cell 0 that cover every cell centre; (values nodes + (2,), the spacing)."""
    from sim.current_models import DoubleGyre

    gyre = DoubleGyre(ndim=2, peak=peak, epsilon=0.0, length_x=float(shape[0]), length_y=float(shape[1]))
    counts = [int(np.ceil((n - 1) / step)) + 1 for n in shape]
    x, y = np.meshgrid(np.arange(counts[0]) * step, np.arange(counts[1]) * step, indexing="ij")
    u, v = gyre._nondim(2.0 * x / shape[0], y / shape[1], 0.0)
    return np.stack([shape[0] / 2.0 * u / gyre.T, shape[1] * v / gyre.T], axis=-1), step


def plan_ms(occ: np.ndarray, start: tuple[float, ...], goal: tuple[float, ...],
            msg: CurrentField | None) -> tuple[float, float, Plan]:
    """A time goal's first plan: (handle_field [s], planning_ms [s], the plan)."""
    m = MissionPlanner(occ, PlannerSettings(), clock=time.perf_counter)
    m.handle_nav(NavState(stamp=1.0, position=(*start, 0.0)[:3], velocity=(0.0, 0.0, 0.0)), 1.0)
    m.handle_current(CurrentEstimate(stamp=1.0, velocity=(0.5, 0.0), sigma=(0.01, 0.01)), 1.0)
    t_field = 0.0
    if msg is not None:
        t0 = time.perf_counter()
        outs = m.handle_field(msg, 1.0)
        t_field = time.perf_counter() - t0
        assert outs and outs[0].data.get("accepted"), outs
    outs = m.handle_goal(Goal(stamp=1.0, position=goal, id="g", cost="time"), 1.0)
    (p,) = [o for o in outs if isinstance(o, Plan)]
    return t_field, p.planning_ms / 1e3, p


def map_rows(label: str, occ: np.ndarray, start: tuple[float, ...], goal: tuple[float, ...],
             repeats: int) -> list[Row]:
    rows: list[Row] = []
    t_uni = median_s(lambda: plan_ms(occ, start, goal, None)[1], repeats)
    rows.append(Row(NAME, f"{label}: time plan, uniform estimate 0.5 m/s (planning_ms)",
                    f"{t_uni * 1e3:.1f} ms"))
    for step in (1, 2):
        values, sp = gyre_nodes(occ.shape, float(step))
        if step == 1:
            assert np.allclose(values, gyre_field(occ.shape, 0.5))  # the same gyre as bench_time_field's
        msg = CurrentField.from_array(values, stamp=1.0, id=f"gyre-{step}", origin=(0.0, 0.0),
                                      spacing=(sp, sp), source="model")
        payload = encode(msg)
        t_dec = median_s(lambda p=payload: (decode(CurrentField, p, max_bytes=FIELD_MAX_PAYLOAD), None)[1],
                         repeats)
        t_res = median_s(lambda m=msg: plan_ms(occ, start, goal, m)[0], repeats)
        t_fld = median_s(lambda m=msg: plan_ms(occ, start, goal, m)[1], repeats)
        nodes = " x ".join(map(str, msg.shape))
        what = f"{label}: double gyre on {nodes} nodes ({step} m, {len(payload) / 1e6:.2f} MB)"
        rows += [Row(NAME, f"{what}: decode + validate", f"{t_dec * 1e3:.1f} ms"),
                 Row(NAME, f"{what}: resample onto the map (handle_field)", f"{t_res * 1e3:.1f} ms"),
                 Row(NAME, f"{what}: time plan (planning_ms)", f"{t_fld * 1e3:.1f} ms ({t_fld / t_uni:.2f}x "
                                                                 "uniform)")]
    return rows


def bus_rows() -> list[Row]:
    """The field and a time goal through a real router and planner (processes) on the 1000^2 map."""
    from bench.support.harness import Stack, wait_for
    from protocol import keys
    from protocol.messages import Event

    rows: list[Row] = []
    with tempfile.TemporaryDirectory(prefix="bench-field-") as d:
        tmp = Path(d)
        np.save(tmp / "big.npy", make_map((1000, 1000)))
        scen = tmp / "big.toml"
        scen.write_text('[map]\nfile = "big.npy"\ncell_size = 1.0\n\n[vehicle]\nstart = [0.0, 0.0]\n'
                        'speed = 1.0\n\n[current]\nmodel = "uniform"\nspeed = 0.0\n')
        st = Stack(tmp, scen)
        try:
            st.start("router", "planner")
            st.connect()
            st.wait_alive(("planner",), timeout=180.0)

            def goal(gid: str) -> Plan:
                st.put(keys.nav(st.vehicle), encode(NavState(stamp=time.time(), position=(0.0, 0.0, 2.0),
                                                             velocity=(0.0, 0.0, 0.0))))
                st.put(keys.goal(st.vehicle), encode(Goal(stamp=time.time(), position=(999.0, 999.0), id=gid,
                                                          cost="time")))
                return wait_for(lambda: next((p for p in st.rec.snapshot("plans") if p.goal_id == gid), None),
                                120, f"the plan of {gid}")

            goal("warm")
            rows.append(Row(NAME, "bus, 1000x1000: time plan, uniform estimate (Plan.planning_ms)",
                            f"{goal('uniform').planning_ms:.0f} ms"))
            for step in (1, 2):
                values, sp = gyre_nodes((1000, 1000), float(step))
                msg = CurrentField.from_array(values, stamp=time.time(), id=f"bus-gyre-{step}",
                                              origin=(0.0, 0.0), spacing=(sp, sp), source="model")
                payload = encode(msg)
                n0 = len(st.rec.snapshot("events"))
                t0 = time.perf_counter()
                st.put(keys.current_field(st.vehicle), payload)

                def adopted(n0: int = n0, fid: str = msg.id) -> Event | None:
                    return next((e for e in st.rec.snapshot("events")[n0:] if e.kind == "current_field"
                                 and e.data.get("id") == fid), None)

                e = wait_for(adopted, 60, "the planner's current_field event")
                dt = time.perf_counter() - t0
                assert e.data.get("accepted"), e.message
                p = goal(f"field-{step}")
                assert p.current_field == msg.id
                what = f"bus, 1000x1000: double gyre on {' x '.join(map(str, msg.shape))} nodes " \
                       f"({len(payload) / 1e6:.2f} MB)"
                rows += [Row(NAME, f"{what}: put -> current_field event", f"{dt * 1e3:.0f} ms"),
                         Row(NAME, f"{what}: time plan (Plan.planning_ms)", f"{p.planning_ms:.0f} ms")]
            st.check_running()
        finally:
            st.close()
            st.stop_all()
    return rows


def run(repeats: int = 5, quick: bool = False) -> list[Row]:
    sc = load_scenario(ROOT / "scenarios" / "demo.toml")
    assert sc.goal is not None
    rows = map_rows("demo 30x30", sc.occupancy(), tuple(sc.start), tuple(sc.goal), repeats)
    big = make_map((1000, 1000))
    rows += map_rows("1000x1000", big, (0.0, 0.0), (999.0, 999.0), 1 if quick else max(1, repeats // 2))
    if not quick:
        rows += bus_rows()
    return rows


def main(argv: list[str] | None = None) -> int:
    return repeats_main(run, __doc__, argv)


if __name__ == "__main__":
    raise SystemExit(main())
