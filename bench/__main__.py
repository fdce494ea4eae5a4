"""Every benchmark of the project in one run, one table.

    python -m bench [--quick] [--only NAME[,NAME]] [--markdown] [--json FILE] [--readme README.md] [--list]

Benchmarks (``--only`` names; ``--list`` prints them):

- planner: plan() against python-tcod (same rules), pyastar2d and skimage MCP (both cut corners), 2D 1000^2 to
           4000^2, 3D 100^3 and 300x300x60, Moving AI arena and orz900d (bench_planner.py)
- time_field: the neural field with cost "time" vs the distance field (1000^2, 100^3; uniform current and a
           double gyre), Zermelo's shear against its closed-form minimum, a jet crossing's arrival times
           (bench_time_field.py)
- coldstart: the planner process from start to its first Plan after a fresh install and warm, its RSS, the
           plain vs compiled kernels' threshold, the demo's onboard RSS per process (bench_coldstart.py)
- current_field: a time goal's plan in a CurrentField (double gyre on the map's cells and on 2 m nodes) vs
           the uniform estimate, with the field's decode and resampling, demo map and 1000^2
           (bench_current_field.py)
- step:    1 m/s step response of the simulated vehicle, both velocity semantics (bench_semantics_step.py)
- zenoh:   round trip of a small msgpack message through a real router, two sessions (bench_zenoh.py)
- dvl:     Water Linked report lines parsed per second, one ping of the simulated A50 (bench_dvl.py)
- loop:    setpoint rate and jitter, goal-to-setpoint latency, CPU and memory of every process during a
           mission of the running stack (bench_loop.py)
- load:    setpoint rate and largest gap under 0, 200 and 2,000 stray datagrams/s and under ArduSub SITL's
           streams, each with and without a busy core (bench_setpoint_load.py)
- starved: the setpoints the vehicle receives (rate, p50 / p99 / max interval, longest gap) while the
           planner solves a 2000^2 map with router, planner, estimator and controller in one cgroup of a
           quarter of one core; the planner's solve time, the controller's and the planner's CPU; without a
           quota, with it, with the planner at SCHED_IDLE and with the controller at SCHED_FIFO
           (bench_starved.py; root)
- matrix:  the estimate's error, the largest cross-track, the flight time and arrival, per vehicle (the
           simulator water_relative and over_ground, ArduSub SITL from $ARDUSUB_SITL) x what the controller
           sends (compensation on / off, right / compensating twice) x current (matrix.py)
- mismatch: the demo mission on a vehicle that is not its model: vehicle (the emulator, ArduSub SITL on
           --physics json, and on --physics sitl as the reference) x current (Gauss-Markov, double gyre;
           still, uniform) x mismatch (nominal, drag +30 %, 5 N tether): true cross-track, arrival, the
           estimate's error and its 2-sigma coverage (bench_mismatch.py)

Prints the machine (CPU model and count, RAM, Python and library versions, date), the one table of every
measured number (benchmark, what, target where there is one, measured) and the matrix. ``--quick`` is a
subset of a few minutes (fewer repeats and samples, the matrix on the simulator in one current, flights
bounded at 30 s); ``--from-json FILE`` prints the tables of an earlier ``--json`` run again; ``--readme
README.md`` also writes every row that has a target, with met / missed, into the README's performance table
(between its two ``<!-- python -m bench: ... -->`` markers). Benchmarks are
timed on a shared machine: the numbers are medians where it makes sense and noisy all the same. A benchmark
that fails is reported in the table and the exit code is 1; a missing optional yardstick (python-tcod,
scikit-image: ``.[bench]``) is one ``skipped`` row, not a failure.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.report import Row, format_table, machine, machine_line, replace_block, rows_table


@dataclass
class Results:
    rows: list[Row]
    matrix: list[dict[str, Any]]
    notes: list[str]
    mismatch: list[dict[str, Any]] = field(default_factory=list)


def log(msg: str) -> None:
    print(f"  [{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def b_planner(quick: bool, res: Results) -> None:
    from bench import bench_planner
    res.rows += bench_planner.run(repeats=3 if quick else 7, log=log,
                                  shapes=bench_planner.QUICK_SHAPES if quick else None, arena=not quick)


def b_time_field(quick: bool, res: Results) -> None:
    from bench import bench_time_field
    res.rows += bench_time_field.run(repeats=3 if quick else 5, quick=quick)


def b_coldstart(quick: bool, res: Results) -> None:
    from bench import bench_coldstart
    res.rows += bench_coldstart.run(repeats=1 if quick else 2, quick=quick, log=log)
def b_current_field(quick: bool, res: Results) -> None:
    from bench import bench_current_field
    res.rows += bench_current_field.run(repeats=3 if quick else 5, quick=quick)


def b_step(quick: bool, res: Results) -> None:
    from bench import bench_semantics_step
    res.rows += bench_semantics_step.rows()


def b_zenoh(quick: bool, res: Results) -> None:
    from bench import bench_zenoh
    res.rows += bench_zenoh.run(samples=300 if quick else 2000, log=log)


def b_dvl(quick: bool, res: Results) -> None:
    from bench import bench_dvl
    res.rows += bench_dvl.run(lines=5_000 if quick else 20_000, pings=200 if quick else 500, log=log)


def b_loop(quick: bool, res: Results) -> None:
    from bench import bench_loop
    res.rows += bench_loop.run(goals=5 if quick else 10, rate_s=10.0 if quick else 30.0, log=log)


def b_load(quick: bool, res: Results) -> None:
    from bench import bench_setpoint_load
    res.rows += bench_setpoint_load.run(seconds=5.0 if quick else 10.0, ardusub=not quick, log=log)
    if quick:
        res.notes.append("--quick: setpoint load on the simulator only, 5 s per condition")


def b_starved(quick: bool, res: Results) -> None:
    from bench import bench_starved
    res.rows += bench_starved.run(runs=1 if quick else 2, goals=2 if quick else 4, log=log)
    if quick:
        res.notes.append("--quick: starved CPU with one run per condition of 2 solves")


def b_matrix(quick: bool, res: Results) -> None:
    from bench import matrix
    vehicles = [v for v in matrix.VEHICLES if not quick or v.startswith("sim/")]
    flights, notes = matrix.run(vehicles, matrix.QUICK_CURRENTS if quick else matrix.CURRENTS, log=log,
                                timeout=30.0 if quick else matrix.TIMEOUT_S)
    if quick:
        notes.append("--quick: the matrix on the simulator only, in one current, flights bounded at 30 s")
    res.matrix += [m.as_dict() for m in flights]
    res.rows += matrix.summary_rows(flights)
    res.notes += notes


def b_mismatch(quick: bool, res: Results) -> None:
    from bench import bench_mismatch as bm
    rows = [r for r in bm.MATRIX if r[0] == "sim" and r[1] != "tether5n"] if quick else list(bm.MATRIX)
    results, notes = bm.run(rows, log=log)
    if quick:
        notes.append("--quick: the mismatch table on the emulator only, without the tether")
    res.mismatch += [asdict(r) for r in results]
    res.notes += notes
    for vehicle in bm.VEHICLES:
        mine = [r for r in results if r.vehicle == vehicle]
        if mine:
            res.rows.append(Row("mismatch", f"{vehicle}: largest true cross-track of {len(mine)} missions",
                                max(r.max_xtrack_m for r in mine), "m", "0.15"))
            ok = sum(r.outcome == "reached" and not r.collided for r in mine)
            res.rows.append(Row("mismatch", f"{vehicle}: arrived without collision", f"{ok}/{len(mine)}"))


def render(m: dict[str, str], cmd: str, wall: float, res: Results, markdown: bool) -> str:
    """The machine, the one table, the matrix and the notes."""
    out = [f"Machine: {machine_line(m)}", f"Command: {cmd} ({wall / 60:.1f} min)", "",
           rows_table(res.rows, markdown)]
    if res.matrix:
        from bench import matrix
        from bench.flights import Measured
        out += ["", "Current-compensation matrix (2D mission 14 x 12 m, a block, (2, 2) -> (11, 9), 1 m/s):",
                "", matrix.table([Measured.from_dict(d) for d in res.matrix], markdown)]
    if res.mismatch:
        from bench import bench_mismatch as bm
        out += ["", "Vehicle x physics x current x mismatch (the demo mission, (3, 3) -> (26, 26) m, 1 m/s):",
                "", bm.table([bm.Result(**{**d, "coverage": tuple(d["coverage"])}) for d in res.mismatch])]
    out += [f"\nnote: {n}" for n in res.notes]
    return "\n".join(out)


def from_json(path: Path, markdown: bool, readme: Path | None = None) -> int:
    """Print the tables of an earlier ``--json`` run again (the matrix's summary rows recomputed)."""
    from bench import matrix
    from bench.flights import Measured
    d = json.loads(path.read_text())
    rows = [Row(**r) for r in d["rows"] if r["bench"] != matrix.NAME]
    res = Results(rows + matrix.summary_rows([Measured.from_dict(x) for x in d["matrix"]]), d["matrix"],
                  d["notes"], d.get("mismatch", []))
    print(render(d["machine"], d["command"], d["wall_s"], res, markdown))
    if readme is not None:
        write_readme(readme, d["machine"], d["command"], res.rows)
    return 1 if d["failed"] else 0


def write_readme(path: Path, m: dict[str, str], cmd: str, rows: list[Row]) -> None:
    """Replace the README's performance block (between report.README_BEGIN / README_END) by the rows that
    have a target, each with its measurement and met / missed, headed by the machine and the command."""
    block = (f"`{cmd}` on {machine_line(m)}; every row with a target (the whole table: "
             "[docs/performance.md](docs/performance.md)):\n\n"
             + rows_table([r for r in rows if r.target], markdown=True))
    path.write_text(replace_block(path.read_text(), block))
    print(f"bench: {path}'s performance table written ({sum(1 for r in rows if r.target)} rows)",
          file=sys.stderr)


BENCHES: dict[str, tuple[str, Callable[[bool, Results], None]]] = {
    "planner": ("plan() vs skimage MCP_Geometric and python-tcod, 2D and 3D", b_planner),
    "time_field": ("time-cost field vs distance field, Zermelo shear, jet crossing", b_time_field),
    "coldstart": ("planner start -> first Plan (fresh, warm), RSS, kernel threshold, demo RSS", b_coldstart),
    "current_field": ("time plan in a CurrentField vs the uniform estimate, decode, resampling",
                      b_current_field),
    "step": ("1 m/s step response of the simulator, both velocity semantics", b_step),
    "zenoh": ("Zenoh round trip through a router, put/subscribe and get/queryable", b_zenoh),
    "dvl": ("DVL report parsing and the simulated A50's ping", b_dvl),
    "loop": ("setpoint rate, jitter, goal->setpoint latency, CPU and RSS per process", b_loop),
    "load": ("setpoint rate and largest gap under stray datagrams and a busy core", b_load),
    "starved": ("setpoints at the vehicle while the planner solves 2000^2 on a quarter of one core",
                b_starved),
    "matrix": ("estimate error, cross-track, flight time: vehicle x controller x current", b_matrix),
    "mismatch": ("cross-track, arrival, estimate error and coverage: vehicle x physics x current x mismatch",
                 b_mismatch),
}


def versions() -> dict[str, str]:
    out = {}
    for dist in ("numpy", "eclipse-zenoh", "numba", "scikit-image", "tcod"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench", description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="a subset of a few minutes")
    ap.add_argument("--only", default="", help=f"comma-separated benchmarks among {', '.join(BENCHES)}")
    ap.add_argument("--markdown", action="store_true", help="Markdown tables (for docs/performance.md)")
    ap.add_argument("--json", type=Path, help="also write every result to this JSON file")
    ap.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    ap.add_argument("--from-json", type=Path, metavar="FILE",
                    help="print the tables of an earlier --json run again, running nothing")
    ap.add_argument("--readme", type=Path, metavar="README.md",
                    help="also write the rows that have a target into this file's performance table "
                         "(between the markers <!-- python -m bench: begin --> and <!-- ... end -->)")
    ns = ap.parse_args(argv)
    if ns.readme is not None:
        try:
            replace_block(ns.readme.read_text(), "")
        except (OSError, ValueError) as exc:
            ap.error(f"--readme {ns.readme}: {exc}")
    if ns.from_json:
        return from_json(ns.from_json, ns.markdown, ns.readme)
    if ns.list:
        for name, (what, _) in BENCHES.items():
            print(f"{name:8} {what}")
        return 0
    names = [n.strip() for n in ns.only.split(",") if n.strip()] or list(BENCHES)
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        ap.error(f"unknown benchmark(s) {', '.join(unknown)}; known: {', '.join(BENCHES)}")
    m = machine(versions())
    res = Results([], [], [])
    failed = []
    t_all = time.monotonic()
    for name in names:
        log(f"{name}: {BENCHES[name][0]}")
        t0 = time.monotonic()
        try:
            BENCHES[name][1](ns.quick, res)
        except Exception as exc:  # one failing benchmark must not lose the others' numbers
            traceback.print_exc()
            failed.append(name)
            res.rows.append(Row(name, "FAILED", f"{type(exc).__name__}: {str(exc).splitlines()[0][:120]}"
                                if str(exc) else type(exc).__name__))
        log(f"{name}: {time.monotonic() - t0:.0f} s")
    wall = time.monotonic() - t_all
    cmd = "python -m bench" + (" --quick" if ns.quick else "") + (f" --only {ns.only}" if ns.only else "")
    print(render(m, cmd, wall, res, ns.markdown))
    if ns.json:
        ns.json.write_text(json.dumps({"machine": m, "command": cmd, "wall_s": wall, "failed": failed,
                                       "rows": [r.as_dict() for r in res.rows], "matrix": res.matrix,
                                       "mismatch": res.mismatch,
                                       "notes": res.notes}, indent=1))
    if ns.readme is not None:
        write_readme(ns.readme, m, cmd, res.rows)
    if failed:
        print(format_table(("failed",), [(f,) for f in failed], ns.markdown), file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
