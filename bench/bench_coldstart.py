"""Benchmark of the planner's cold start and memory: process start -> first Plan, and its RSS.

    python bench/bench_coldstart.py [--repeats N] [--size 1000] [--quick]

Runs the planner service as a process (``python -m services.planner``, as the launcher does) against a
router on a free loopback port, from a fresh copy of the source tree (no ``__pycache__``: the state of a
fresh clone after ``pip install -e .``).  numba's cache then lives in the copy's
``services/planner/__pycache__`` (the default for an installed package) and Python writes its bytecode
next to the sources, so the first run is a fresh install and the second on the same copy a warm start.  A
navigation publisher puts the vehicle at the start at 20 Hz from before the process starts; once the planner
announces itself one goal is sent.  Measured: the time from ``Popen`` to the planner's presence and to its
first Plan of the goal, and the planner's CPU time by then (utime + stime: less sensitive to a shared
machine's load; a ``compile`` process it starts is not counted); VmRSS when it is up (idle) and VmRSS / VmHWM
after the plan (/proc/PID/status), and
for a map above ``compile_above`` again once its status says ``kernels: compiled``.  Maps: the demo scenario
(30 x 30 cells: the plain kernels, numba never loaded) and a ``--size`` square map with 20 % random 3 x 3
blocks (the compiled kernels).  The README's demo (``deploy.launch``): peak VmRSS and CPU of each process.

The threshold between the two forms (``--probe``, a child process per form): the plain kernels' time per
settled cell, and the compiled ones' per cell plus their load (numba import and cache load in a new
process), on random 2D maps; the break-even map size is where a complete solve costs the same.
Targets (issue 19): first Plan <= 2 s after a fresh install, <= 0.5 s warm.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.bench_loop import make_map
from bench.report import Row, rows_table
from bench.support.harness import ROOT, query_status, wait_for
from protocol import keys
from protocol.bus import BusConfig, open_session, subscribe_decoded, subscribe_presence
from protocol.codec import ENCODING, encode
from protocol.messages import Goal, NavState, Plan
from protocol.net import free_port

NAME = "coldstart"
#: what a fresh clone needs to run the planner
TREE = ("protocol", "services", "deploy", "sim", "sitl", "scenarios", "maps", "pyproject.toml")


def fresh_clone(dst: Path, tree: Path = ROOT) -> Path:
    """A copy of the source ``tree`` without any ``__pycache__`` (bytecode, numba's cache)."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc")
    for name in TREE:
        src = tree / name
        if src.is_dir():
            shutil.copytree(src, dst / name, ignore=ignore)
        else:
            shutil.copy2(src, dst / name)
    return dst


def proc_status(pid: int) -> dict[str, float]:
    """VmRSS and VmHWM [MiB] of ``pid``."""
    out: dict[str, float] = {}
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return out
    for line in text.splitlines():
        k, _, v = line.partition(":")
        if k in ("VmRSS", "VmHWM"):
            out[k] = int(v.split()[0]) / 1024
    return out


#: variables that would make a run unlike an installed package's: numba's cache elsewhere, no bytecode
#: written (a real first start writes it, the next one reads it)
UNSET = ("NUMBA_CACHE_DIR", "PYTHONPYCACHEPREFIX", "PYTHONDONTWRITEBYTECODE")


def child_env(tree: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in UNSET}
    env.update(PYTHONPATH=str(tree), PYTHONUNBUFFERED="1")
    return env


def cpu_seconds(pid: int) -> float:
    """utime + stime of ``pid`` [s] (/proc/PID/stat; its children not included); NaN if gone."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return float("nan")


def llvm_mapped(pid: int) -> bool:
    """Whether numba's LLVM (llvmlite's shared library) is mapped into ``pid``."""
    try:
        return "llvmlite" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


class Bench:
    """A router and an observing session shared by the runs."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.router_log = open(tmp / "router.log", "ab")
        self.router = subprocess.Popen([sys.executable, "-m", "deploy.router", "--listen", self.endpoint],
                                       cwd=ROOT, stdout=self.router_log, stderr=subprocess.STDOUT)
        self.session = open_session(BusConfig(connect=(self.endpoint,)))
        self.lock = threading.Lock()
        self.alive: set[str] = set()

    def close(self) -> None:
        self.session.close()
        from deploy import procs
        procs.stop(self.router, 10.0)
        self.router_log.close()

    def run(self, clone: Path, vehicle: str, args: list[str], start: tuple[float, ...],
            goal: tuple[float, ...], wait_compiled: bool, timeout: float = 240.0) -> dict[str, Any]:
        """One planner process from start to its first Plan (and to its compiled kernels)."""
        plans: list[tuple[float, Plan]] = []
        alive: set[str] = set()
        subs = [subscribe_decoded(self.session, keys.plan(vehicle), Plan,
                                  lambda p: plans.append((time.monotonic(), p)), lock=self.lock),
                subscribe_presence(self.session, keys.alive_all(vehicle), alive, self.lock)]
        nav_pub = self.session.declare_publisher(keys.nav(vehicle))
        stop = threading.Event()

        def navigate() -> None:
            while not stop.is_set():
                nav_pub.put(encode(NavState(stamp=time.time(), position=(*start, 2.0)[:3],
                                            velocity=(0.0, 0.0, 0.0))))
                stop.wait(0.05)

        nav = threading.Thread(target=navigate, daemon=True)
        nav.start()
        env = child_env(clone)
        log = open(self.tmp / f"{vehicle}.log", "ab")
        t0 = time.monotonic()
        p = subprocess.Popen([sys.executable, "-m", "services.planner", *args, "--vehicle", vehicle,
                              "--connect", self.endpoint], cwd=clone, env=env, stdout=log,
                             stderr=subprocess.STDOUT)
        out: dict[str, Any] = {}
        try:
            def up() -> bool:
                if p.poll() is not None:
                    raise AssertionError(f"planner exited {p.returncode}: see {log.name}")
                with self.lock:
                    return "planner" in alive
            wait_for(up, timeout, "the planner's presence", period=0.005)
            out["up_s"] = time.monotonic() - t0
            out["idle"] = proc_status(p.pid)
            self.session.put(keys.goal(vehicle), encode(Goal(stamp=time.time(), position=goal, id="first")),
                             encoding=zenoh.Encoding(ENCODING))

            def planned() -> float | None:
                with self.lock:
                    return next((t for t, pl in plans if pl.goal_id == "first"), None)
            out["plan_s"] = wait_for(planned, timeout, "the first plan", period=0.005) - t0
            out["planned"] = proc_status(p.pid)
            out["plan_cpu_s"] = cpu_seconds(p.pid)  # less sensitive than plan_s to a shared machine's load
            if wait_compiled:
                def compiled() -> bool:
                    st = query_status(self.session, vehicle, "planner", timeout=2.0)
                    # a planner without the field (an older tree) compiles before it announces itself
                    return st is not None and st.details.get("kernels", "compiled") == "compiled"
                wait_for(compiled, timeout, "the compiled kernels", period=0.2)
                out["compiled_s"] = time.monotonic() - t0
                out["compiled"] = proc_status(p.pid)
            st = query_status(self.session, vehicle, "planner", timeout=2.0)
            out["kernels"] = st.details.get("kernels") if st is not None else None
            out["llvm"] = llvm_mapped(p.pid)
        finally:
            stop.set()
            nav.join(2)
            from deploy import procs
            procs.stop(p, 10.0)
            log.close()
            for s in subs:
                s.undeclare()
            nav_pub.undeclare()
        return out


Case = tuple[list[str], tuple[float, ...], tuple[float, ...], bool]


def scenarios(tmp: Path, size: int) -> dict[str, Case]:
    """name -> (planner arguments relative to a clone, start, goal [m], waits for compiled kernels)."""
    make_map(size, 3, tmp / f"big{size}.npy")
    return {
        "demo": (["--scenario", "scenarios/demo.toml"], (3.0, 3.0), (26.0, 26.0), False),
        f"{size}²": (["--map", str(tmp / f"big{size}.npy"), "--cell-size", "1"], (3.0, 3.0),
                     (float(size - 4), float(size - 4)), True),
    }


# -- the threshold: plain vs compiled per settled cell ---------------------------------------------------


PROBE_SIZES = (60, 120, 200)


def probe(form: str) -> dict[str, Any]:
    """In this (new) process: the first solve's cost and the time per settled cell of one kernel form,
    complete solves of random 2D maps (20 % obstacles)."""
    from services.planner.field import NeuralField

    limit = 0 if form == "compiled" else 10**12
    out: dict[str, Any] = {"form": form, "per_cell_us": {}}
    rng = np.random.default_rng(0)
    t = time.perf_counter()
    NeuralField(np.zeros((3, 3), dtype=bool), (0, 0), compile_above=limit).complete()
    out["first_s"] = time.perf_counter() - t  # numba import + cache load (compiled), ~0 (plain)
    for n in PROBE_SIZES:
        occ = rng.random((n, n)) < 0.2
        occ[0, 0] = False
        ts = []
        for _ in range(3):
            f = NeuralField(occ, (0, 0), compile_above=limit)
            t = time.perf_counter()
            f.complete()
            ts.append(time.perf_counter() - t)
        out["per_cell_us"][n] = min(ts) / f.expanded * 1e6
    out["numba"] = "numba" in sys.modules
    return out


def run_probe(form: str) -> dict[str, Any]:
    r = subprocess.run([sys.executable, __file__, "--probe", form], cwd=ROOT, capture_output=True, text=True,
                       timeout=600, env={**os.environ, "PYTHONPATH": str(ROOT)})
    if r.returncode != 0:
        raise RuntimeError(f"probe {form} failed: {r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def threshold_rows() -> list[Row]:
    run_probe("compiled")  # fills numba's cache if this tree's kernels changed
    plain, comp = run_probe("plain"), run_probe("compiled")
    rows = []
    pu = statistics.median(plain["per_cell_us"].values())
    cu = statistics.median(comp["per_cell_us"].values())
    rows.append(Row(NAME, "plain kernels: time per settled cell (complete solves, "
                    f"{', '.join(f'{n}²' for n in PROBE_SIZES)}; numba loaded: {plain['numba']})", pu, "us",
                    note=" / ".join(f"{v:.1f}" for v in plain["per_cell_us"].values())))
    rows.append(Row(NAME, "compiled kernels: time per settled cell", cu, "us",
                    note=" / ".join(f"{v:.2f}" for v in comp["per_cell_us"].values())))
    rows.append(Row(NAME, "compiled kernels: numba import + cache load in a new process", comp["first_s"],
                    "s"))
    rows.append(Row(NAME, "break-even: settled cells where plain = compiled + load",
                    comp["first_s"] / ((pu - cu) * 1e-6), "cells", note="the default compile_above: 40000"))
    return rows


# -- the demo's onboard services -------------------------------------------------------------------------


ONBOARD = ("router", "planner", "estimator", "controller")


def demo_memory(tree: Path = ROOT, timeout: float = 240.0) -> dict[str, dict[str, float]]:
    """The README's demo (``deploy.launch --scenario scenarios/demo.toml --exit-on-arrival``) from ``tree``:
    per child process (named by the launcher's ``started NAME (pid N)`` lines), the peak VmRSS sampled every
    0.2 s, its VmHWM at the last sample, its CPU time [s] and how long it was seen [s] (``cpu_s``,
    ``wall_s``: start-up included), and the CPU time over the flight, from the launcher's ``goal ... sent``
    line to the planner's ``goal_reached`` of the scenario's goal (``flight_cpu_s``, ``flight_s``)."""
    env = child_env(tree)
    p = subprocess.Popen([sys.executable, "-m", "deploy.launch", "--scenario", "scenarios/demo.toml",
                          "--exit-on-arrival"], cwd=tree, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)
    pids: dict[str, int] = {}
    peak: dict[str, dict[str, float]] = {}
    lines: list[str] = []
    marks: dict[str, float] = {}  # "goal", "arrived": monotonic [s]

    def read() -> None:
        assert p.stdout is not None
        for line in p.stdout:
            lines.append(line)
            m = re.search(r"started (\w+) \(pid (\d+)\)", line)
            if m:
                pids[m.group(1)] = int(m.group(2))
            if re.search(r"launch: goal \[.*\] m sent", line):
                marks.setdefault("goal", time.monotonic())
            if "goal_reached: goal scenario-goal" in line:
                marks.setdefault("arrived", time.monotonic())

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    hz = os.sysconf("SC_CLK_TCK")
    deadline = time.monotonic() + timeout
    at: dict[str, dict[str, tuple[float, float]]] = {}  # name -> mark -> (monotonic, CPU [s]) first seen
    last: dict[str, tuple[float, float]] = {}  # name -> its last sample
    try:
        while p.poll() is None and time.monotonic() < deadline:
            for name, pid in list(pids.items()):
                st = proc_status(pid)
                try:
                    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
                    cpu = (int(f[11]) + int(f[12])) / hz
                except (OSError, IndexError):
                    continue
                if st:
                    now = time.monotonic()
                    d = peak.setdefault(name, {"VmRSS": 0.0, "VmHWM": 0.0, "cpu_s": 0.0, "t0": now})
                    d["wall_s"] = now - d["t0"]
                    d["VmRSS"] = max(d["VmRSS"], st.get("VmRSS", 0.0))
                    d["VmHWM"] = max(d["VmHWM"], st.get("VmHWM", 0.0))
                    d["cpu_s"] = cpu
                    last[name] = (now, cpu)
                    for mark in list(marks):
                        at.setdefault(name, {}).setdefault(mark, (now, cpu))
            time.sleep(0.2)
    finally:
        if p.poll() is None:
            from deploy import procs
            procs.stop(p, 20.0)
        reader.join(5)
    if p.returncode != 0:
        raise RuntimeError(f"the demo exited {p.returncode}: {''.join(lines[-20:])}")
    for name, d in peak.items():
        m = at.get(name, {})
        if "arrived" in marks and "arrived" not in m and name in last:
            m["arrived"] = last[name]  # it ended (the launcher stops it on arrival) before a sample saw it
        if "goal" in m and "arrived" in m:
            d["flight_s"] = m["arrived"][0] - m["goal"][0]
            d["flight_cpu_s"] = m["arrived"][1] - m["goal"][1]
    return peak


def demo_rows(tree: Path = ROOT) -> list[Row]:
    peak = demo_memory(tree)

    def pct(d: dict[str, float], cpu: str = "cpu_s", wall: str = "wall_s") -> float:
        return 100 * d[cpu] / d[wall] if d.get(wall) else math.nan

    rows = [Row(NAME, f"demo: {name} peak VmRSS", peak[name]["VmRSS"], "MiB",
                note=f"VmHWM {peak[name]['VmHWM']:.1f} MiB, CPU {peak[name]['cpu_s']:.2f} s in "
                f"{peak[name]['wall_s']:.0f} s = {pct(peak[name]):.1f} % of a core (start-up included), "
                f"{pct(peak[name], 'flight_cpu_s', 'flight_s'):.1f} % from the goal to arrival")
            for name in (*ONBOARD, "sim") if name in peak]
    total = sum(peak[n]["VmRSS"] for n in ONBOARD if n in peak)
    rows.append(Row(NAME, "demo: onboard services (router, planner, estimator, controller) together, "
                    "sum of peak VmRSS", total, "MiB", "<= 200", note=verdict(total, 200.0)))
    on = [peak[n] for n in ONBOARD if n in peak]
    cpu = sum(pct(d) for d in on)
    flight = sum(pct(d, "flight_cpu_s", "flight_s") for d in on)
    secs = max((d.get("flight_s", math.nan) for d in on), default=math.nan)
    rows.append(Row(NAME, "demo: onboard services together, CPU (the whole run, start-up included)", cpu,
                    "% of a core", "<= 10", note=f"{verdict(cpu, 10.0)}; sum of each process's CPU time "
                    "over its lifetime (utime + stime)"))
    rows.append(Row(NAME, "demo: onboard services together, CPU from the goal to arrival", flight,
                    "% of a core", "<= 10", note=f"{verdict(flight, 10.0)}; {secs:.0f} s of flight"))
    return rows


# -- the whole benchmark ---------------------------------------------------------------------------------


def verdict(value: float, limit: float) -> str:
    return "met" if value <= limit else "missed"


def run(repeats: int = 2, size: int = 1000, quick: bool = False,
        log: Callable[[str], None] = print, tree: Path = ROOT) -> list[Row]:
    """Every row; ``tree``: the source tree measured (a copy of it: e.g. an older checkout)."""
    tmp = Path(tempfile.mkdtemp(prefix="bench-coldstart-"))
    b = Bench(tmp)
    rows: list[Row] = []
    try:
        k = 0
        for name, (args, start, goal, wait) in scenarios(tmp, size).items():
            runs: dict[str, list[dict[str, Any]]] = {"fresh": [], "warm": []}
            for i in range(1 if quick and name != "demo" else repeats):
                clone = fresh_clone(tmp / f"clone{k}", tree)
                for state in ("fresh", "warm"):
                    k += 1
                    r = b.run(clone, f"cold{k}", args, start, goal, wait)
                    log(f"{name} {state} #{i + 1}: up {r['up_s']:.2f} s, plan {r['plan_s']:.2f} s "
                        f"(planner CPU {r['plan_cpu_s']:.2f} s), "
                        f"RSS idle {r['idle'].get('VmRSS', 0):.0f} MiB, after the plan "
                        f"{r['planned'].get('VmRSS', 0):.0f} MiB (HWM {r['planned'].get('VmHWM', 0):.0f}), "
                        f"kernels {r['kernels']}, LLVM mapped {r['llvm']}"
                        + (f"; compiled at {r['compiled_s']:.1f} s, RSS {r['compiled'].get('VmRSS', 0):.0f}"
                           f" MiB" if 'compiled_s' in r else ""))
                    runs[state].append(r)
                shutil.rmtree(clone, ignore_errors=True)
            for state, limit in (("fresh", 2.0), ("warm", 0.5)):
                rs = runs[state]
                t = statistics.median(r["plan_s"] for r in rs)
                what = "fresh install" if state == "fresh" else "warm start"
                rows.append(Row(NAME, f"{name}: planner process start -> first Plan, {what}, "
                                f"median of {len(rs)}",
                                t, "s", f"<= {limit:g}", note=f"{verdict(t, limit)}; up (presence) "
                                f"{statistics.median(r['up_s'] for r in rs):.2f} s; planner CPU to the plan "
                                f"{statistics.median(r['plan_cpu_s'] for r in rs):.2f} s; kernels "
                                f"{rs[-1]['kernels']}"))
            rs = runs["warm"] + runs["fresh"]
            rows.append(Row(NAME, f"{name}: planner VmRSS idle (up) / after the first plan",
                            statistics.median(r["planned"]["VmRSS"] for r in rs), "MiB",
                            note=f"idle {statistics.median(r['idle']['VmRSS'] for r in rs):.1f} MiB, "
                            f"VmHWM {max(r['planned']['VmHWM'] for r in rs):.1f} MiB"))
            if wait:
                rows.append(Row(NAME, f"{name}: planner VmRSS once compiled (status kernels: compiled)",
                                statistics.median(r["compiled"]["VmRSS"] for r in rs), "MiB",
                                note=f"VmHWM {max(r['compiled']['VmHWM'] for r in rs):.1f} MiB; compiled "
                                f"{statistics.median(r['compiled_s'] for r in runs['fresh']):.1f} s (fresh) "
                                f"/ {statistics.median(r['compiled_s'] for r in runs['warm']):.1f} s (warm) "
                                "after the start"))
        if tree == ROOT:
            rows += threshold_rows()
        if not quick:
            clone = fresh_clone(tmp / "demo-clone", tree)
            demo_memory(clone)  # numba's cache filled (an older tree compiles for any map)
            rows += demo_rows(clone)
    finally:
        b.close()
        shutil.rmtree(tmp, ignore_errors=True)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--repeats", type=int, default=2,
                    help="fresh clones per map (each: a fresh and a warm run)")
    ap.add_argument("--size", type=int, default=1000, help="side of the large map [cells]")
    ap.add_argument("--quick", action="store_true", help="one clone for the large map")
    ap.add_argument("--tree", type=Path, default=ROOT,
                    help="measure a copy of this source tree (default: this one), e.g. an older checkout")
    ap.add_argument("--probe", choices=("plain", "compiled"), help=argparse.SUPPRESS)
    ns = ap.parse_args()
    if ns.probe:
        print(json.dumps(probe(ns.probe)))
        return 0
    print(rows_table(run(ns.repeats, ns.size, ns.quick, tree=ns.tree.resolve())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
