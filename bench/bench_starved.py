"""Benchmark (issue 19, "Starved CPU"): the setpoints the vehicle receives while the planner solves a
2000² map with the onboard services confined to a quarter of one core.

    python -m bench.bench_starved [--size 2000] [--runs 2] [--goals 4] [--quota-us 25000]
                                  [--period-us 100000] [--controller-rt PRIO] [--no-planner-idle] [--markdown]

The running stack (router, planner, estimator, controller and ``python -m sim``, the SITL harness) on a
``--size``² map of 20 % random obstacle blocks (bench_loop's map), the vehicle under way to the far corner.
Then, per trial, ``--goals`` new far goals one after the other, each sent when the previous one's Plan
arrived, so the planner solves a whole-map field all the time; the windows from each goal's ``put`` to its
Plan's arrival are measured:

* the SET_POSITION_TARGET_LOCAL_NED datagrams as the vehicle receives them: the simulator's MAVLink link
  runs through a UDP relay (a child process outside the quota) that stamps each one on arrival;
* rate, p50 / p99 / max interval and the longest gap (the windows' edges count) of those, and the p99 of
  the controller's own Setpoint stamps (``uuv/{v}/setpoint``, what bench_loop measures);
* the planner's solve (goal ``put`` -> Plan received, and the Plan's ``planning_ms``), the controller's and
  the planner's CPU [% of one core].

The trials: once without a quota (the reference), ``--runs`` times with router, planner, estimator and
controller in one cgroup of ``--quota-us`` / ``--period-us`` (cgroup v1 ``cpu.cfs_quota_us``, else v2
``cpu.max``; without either, the four are pinned to one core beside a busy process: the row says which),
the simulator and the relay outside; once more with the planner at SCHED_IDLE, and with ``--controller-rt``
``--runs`` times with the controller at that SCHED_FIFO priority (deploy/procs.py ``set_realtime``). Where
the kernel groups real-time tasks (``cpu.rt_runtime_us``), part of the quota is the group's real-time
budget (``RT_RUNTIME_US``, ``RT_CONTROLLER_US``), the CFS quota the rest. The cgroup is removed after each
trial, also on error. Root only; the numbers depend on what else the machine runs (say it next to them).
docs/performance.md, "Starved CPU".
"""

from __future__ import annotations

import argparse
import contextlib
import os
import select
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.bench_loop import make_map
from bench.bench_setpoint_load import Child, _spin
from bench.report import ProcSampler, Row, clock_ticks, rows_table
from bench.support.harness import Stack, wait_for
from deploy import procs
from protocol import keys
from protocol.codec import encode
from protocol.messages import Goal
from protocol.net import free_port
from services.planner import plan

NAME = "starved"
ONBOARD = ("router", "planner", "estimator", "controller")
CGROUP_V1 = Path("/sys/fs/cgroup/cpu")
CGROUP_V2 = Path("/sys/fs/cgroup/unified")
SETPOINT_MSGID = 84  # SET_POSITION_TARGET_LOCAL_NED
P99_TARGET_MS = 60.0
#: [s] a window ends this long before the Plan's arrival: the controller steps at once on a new plan,
#: one setpoint that is no tick of its 20 Hz
END_MARGIN = 0.06
RATE_TARGET_HZ = 19.5
#: setpoints inside a trial's windows below which its rate and p99 are not judged (one second at 20 Hz)
MIN_SETPOINTS = 20
#: [us per RT_PERIOD_US] the cgroup's real-time budget (cgroup v1 with real-time group scheduling), taken
#: from the quota so that the total stays ``--quota-us`` / ``--period-us``: every Zenoh session has
#: SCHED_FIFO 1 threads (its shared-memory watchdog, "Watchdog Confir"), which a group without a budget
#: refuses (EINVAL) ...
RT_RUNTIME_US = 10_000
#: ... and with the controller at SCHED_FIFO, its share (it takes 7-8 % of a core on a loaded machine,
#: in bursts of tens of ms when it decodes a new plan: hence the kernel's default period of 1 s)
RT_CONTROLLER_US = 150_000
RT_PERIOD_US = 1_000_000
VEHICLE_RT = 20  # SCHED_FIFO of the simulator and the relay (not onboard; deploy.launch --realtime 20)
CONTROLLER_RT = 10  # SCHED_FIFO priority of the controller in the fixed trials (its systemd unit's)


# ------------------------------------------------------------------ pure helpers
def mavlink_msgids(data: bytes) -> list[int]:
    """The message ids of the MAVLink v1 / v2 frames packed back to back in one datagram; stops at the
    first byte that starts no frame or at a truncated frame."""
    out: list[int] = []
    i = 0
    while i + 8 <= len(data):
        magic, n = data[i], data[i + 1]
        if magic == 0xFD and i + 10 <= len(data):
            size = 12 + n + (13 if data[i + 2] & 0x01 else 0)
            msgid = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
        elif magic == 0xFE:
            size, msgid = 8 + n, data[i + 5]
        else:
            break
        if i + size > len(data):
            break
        out.append(msgid)
        i += size
    return out


@dataclass(frozen=True, slots=True)
class Intervals:
    """Setpoint timing over measurement windows: intervals between consecutive stamps of a window."""

    count: int  # stamps inside the windows
    seconds: float  # the windows' total length
    mean_ms: float
    p50_ms: float
    p99_ms: float
    max_ms: float
    gap_ms: float  # the longest time without a stamp, the windows' edges counting as stamps

    @property
    def rate_hz(self) -> float:
        """Setpoints per second of the windows: the count over their length.  A regular stream at any phase
        puts rate x length stamps in a window on average (one more or less in each), so the count is not
        biased; 1 / the mean interval is, when throttled ticks come in bursts (a 100 ms gap, then two at once:
        the mean of the intervals inside a short window then reads 30 Hz)."""
        return self.count / self.seconds if self.seconds > 0 else float("nan")


def interval_stats(stamps: Sequence[float], windows: Sequence[tuple[float, float]]) -> Intervals:
    """:class:`Intervals` of ``stamps`` [s] inside ``windows`` [(t0, t1), s]; NaN percentiles with fewer
    than two stamps in every window."""
    stamps = sorted(stamps)
    diffs: list[float] = []
    gap, count, seconds = 0.0, 0, 0.0
    for t0, t1 in windows:
        inside = [s for s in stamps if t0 <= s <= t1]
        count += len(inside)
        seconds += t1 - t0
        diffs += [b - a for a, b in zip(inside, inside[1:], strict=False)]
        edges = [t0, *inside, t1]
        gap = max(gap, *(b - a for a, b in zip(edges, edges[1:], strict=False)))
    d = np.asarray(diffs) * 1e3
    nan = float("nan")
    if not d.size:
        return Intervals(count, seconds, nan, nan, nan, nan, gap * 1e3)
    return Intervals(count, seconds, float(d.mean()), float(np.median(d)), float(np.percentile(d, 99)),
                     float(d.max()), gap * 1e3)


def verdict(measured: float, limit: float, upper: bool = True) -> str:
    """``met`` / ``missed`` of ``measured`` against ``limit`` (``upper``: at most, else at least)."""
    ok = measured <= limit if upper else measured >= limit
    return "met" if ok else "missed"


def cpu_cgroup(proc_cgroup: str) -> str | None:
    """The cgroup v1 ``cpu`` controller's path in the text of /proc/PID/cgroup (``3:cpu,cpuacct:/a``)."""
    for ln in proc_cgroup.splitlines():
        parts = ln.split(":", 2)
        if len(parts) == 3 and "cpu" in parts[1].split(","):
            return parts[2]
    return None


# ------------------------------------------------------------------ confinement
def _write(path: Path, text: str) -> None:
    try:
        path.write_text(text)
    except OSError as exc:
        raise OSError(exc.errno, f"writing {text} to {path}: {exc.strerror}") from exc


def _threads(pid: int) -> list[int]:
    try:
        return [int(t) for t in os.listdir(f"/proc/{pid}/task")]
    except FileNotFoundError:
        return []


@dataclass
class Confinement:
    """Processes confined to ``quota_us / period_us`` of one core: a cgroup v1 / v2 with that CPU quota,
    else pinned to the last core beside a busy process. :meth:`close` undoes it (always called by
    :func:`confined`)."""

    quota_us: int  # the whole group's: the CFS quota is quota_us - rt_runtime_us where there is one
    period_us: int
    rt_runtime_us: int = RT_RUNTIME_US
    how: str = ""
    group: Path | None = None
    _origin: dict[int, Path] = field(default_factory=dict)
    _affinity: dict[int, set[int]] = field(default_factory=dict)
    _spinner: Child | None = None

    def open(self, pids: Sequence[int]) -> None:
        name = f"uuv-starved-{os.getpid()}"
        errors = []
        for make in (self._v1, self._v2):
            try:
                make(name)
                for pid in pids:
                    self._enter(pid)
                return
            except OSError as exc:
                errors.append(f"{type(exc).__name__}: {exc}")
                self._leave()
        self._pin(pids)
        self.how = f"taskset to one core beside a busy process (cgroups refused: {'; '.join(errors)})"

    def _v1(self, name: str) -> None:
        g = CGROUP_V1 / name
        g.mkdir()
        self.group = g
        rt, cfs = "", self.quota_us
        if (g / "cpu.rt_runtime_us").exists():  # the kernel groups real-time tasks too
            _write(g / "cpu.rt_period_us", str(RT_PERIOD_US))
            _write(g / "cpu.rt_runtime_us", str(self.rt_runtime_us))
            cfs -= round(self.rt_runtime_us * self.period_us / RT_PERIOD_US)
            rt = f" + cpu.rt_runtime_us {self.rt_runtime_us} / {RT_PERIOD_US}"
        _write(g / "cpu.cfs_period_us", str(self.period_us))
        _write(g / "cpu.cfs_quota_us", str(cfs))
        self.how = f"cgroup v1 cpu.cfs_quota_us {cfs} / {self.period_us}{rt}"

    def _v2(self, name: str) -> None:
        if "cpu" not in (CGROUP_V2 / "cgroup.controllers").read_text().split():
            raise OSError(f"no cpu controller in {CGROUP_V2}")
        g = CGROUP_V2 / name
        g.mkdir()
        self.group = g
        _write(g / "cpu.max", f"{self.quota_us} {self.period_us}")
        self.how = f"cgroup v2 cpu.max = {self.quota_us} {self.period_us}"

    def _enter(self, pid: int) -> None:
        assert self.group is not None
        if self.group.is_relative_to(CGROUP_V1):
            was = cpu_cgroup(Path(f"/proc/{pid}/cgroup").read_text()) or "/"
        else:
            was = next((ln.split(":", 2)[2] for ln in Path(f"/proc/{pid}/cgroup").read_text().splitlines()
                        if ln.startswith("0::")), "/")
        root = CGROUP_V1 if self.group.is_relative_to(CGROUP_V1) else CGROUP_V2
        self._origin[pid] = root / was.lstrip("/")
        _write(self.group / "cgroup.procs", str(pid))

    def _leave(self) -> None:
        g, self.group = self.group, None
        if g is None:
            return
        with contextlib.suppress(OSError):
            for ln in (g / "cgroup.procs").read_text().split():
                pid = int(ln)
                dest = self._origin.get(pid, g.parent)
                with contextlib.suppress(OSError):
                    (dest / "cgroup.procs").write_text(str(pid))
        deadline = time.monotonic() + 5.0
        while True:
            try:
                g.rmdir()
                return
            except FileNotFoundError:
                return
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    def _pin(self, pids: Sequence[int]) -> None:
        core = max(os.sched_getaffinity(0))
        for pid in pids:
            for tid in _threads(pid):
                with contextlib.suppress(OSError):
                    self._affinity[tid] = os.sched_getaffinity(tid)
                    os.sched_setaffinity(tid, {core})
        self._spinner = Child(_spin).__enter__()
        with contextlib.suppress(OSError):
            os.sched_setaffinity(self._spinner.proc.pid or 0, {core})

    def close(self) -> None:
        try:
            if self._spinner is not None:
                self._spinner.__exit__()
                self._spinner = None
            for tid, cpus in self._affinity.items():
                with contextlib.suppress(OSError):
                    os.sched_setaffinity(tid, cpus)
            self._affinity.clear()
        finally:
            self._leave()


@contextlib.contextmanager
def confined(pids: Sequence[int], quota_us: int, period_us: int, rt_runtime_us: int = RT_RUNTIME_US
             ) -> Iterator[Confinement]:
    c = Confinement(quota_us, period_us, rt_runtime_us)
    try:
        c.open(pids)
        yield c
    finally:
        c.close()


def policies(pid: int) -> dict[int, tuple[int, int]]:
    """(policy, priority) of every thread of ``pid``."""
    out = {}
    for tid in _threads(pid):
        with contextlib.suppress(OSError):
            out[tid] = (os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority)
    return out


def set_policies(saved: dict[int, tuple[int, int]]) -> None:
    """Threads back to what :func:`policies` saw (threads gone meanwhile are skipped)."""
    for tid, (policy, prio) in saved.items():
        with contextlib.suppress(OSError):
            os.sched_setscheduler(tid, policy, os.sched_param(prio))


def set_idle(pid: int) -> None:
    """Every SCHED_OTHER thread of ``pid`` to SCHED_IDLE (Zenoh's real-time ones stay)."""
    for tid, (policy, _) in policies(pid).items():
        if policy == os.SCHED_OTHER:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(tid, os.SCHED_IDLE, os.sched_param(0))


# ------------------------------------------------------------------ the vehicle-side tap
def _tap(listen: int, controller: int, out: str) -> None:
    """Child process: relay the simulator's datagrams on ``listen`` to the controller's port and back,
    appending the arrival time of every setpoint datagram from the controller to ``out``."""
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", listen))
    ctl = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    ctl.bind(("127.0.0.1", 0))
    peer = None
    with open(out, "a", buffering=1) as f:
        while True:  # ended by the parent (SIGTERM to this pid)
            ready, _, _ = select.select([vehicle, ctl], [], [], 1.0)
            for s in ready:
                data, addr = s.recvfrom(65535)
                if s is vehicle:
                    peer = addr
                    ctl.sendto(data, ("127.0.0.1", controller))
                elif peer is not None:
                    t = time.time()
                    vehicle.sendto(data, peer)
                    if SETPOINT_MSGID in mavlink_msgids(data):
                        f.write(f"{t:.6f}\n")


def read_stamps(path: Path) -> list[float]:
    return [float(x) for x in path.read_text().split()] if path.exists() else []


# ------------------------------------------------------------------ the benchmark
@dataclass
class Trial:
    label: str
    quota: bool
    rt: int | None = None  # the controller's SCHED_FIFO priority
    planner_idle: bool = False  # the planner's threads at SCHED_IDLE
    windows: list[tuple[float, float]] = field(default_factory=list)
    solve_s: list[float] = field(default_factory=list)
    planning_ms: list[float] = field(default_factory=list)
    how: str = "none"
    cpu: dict[str, float] = field(default_factory=dict)


def far_goals(occ: np.ndarray, start: tuple[int, int], k: int, seed: int) -> list[tuple[int, int]]:
    """``k`` distinct free cells in the far half of the map that plan() reaches from ``start``."""
    rng = np.random.default_rng(seed)
    n = occ.shape[0]
    out: list[tuple[int, int]] = []
    while len(out) < k:
        c = (int(rng.integers(n // 2, n - 4)), int(rng.integers(4, n - 4)))
        if not occ[c] and c not in out and plan(occ, start, c).reached:
            out.append(c)
    return out


def _solve(st: Stack, cell: tuple[int, int], gid: str, timeout: float) -> tuple[float, float, float]:
    """Send goal ``gid``; (put time, Plan arrival time [s, wall], the Plan's planning_ms)."""
    n_plans = len(st.rec.snapshot("plans"))
    t_put = time.time()
    goal = Goal(stamp=t_put, position=(float(cell[0]), float(cell[1])), id=gid)
    st.put(keys.goal(st.vehicle), encode(goal))

    def got():
        st.check_running()
        return next((p for p in st.rec.snapshot("plans")[n_plans:] if p.goal_id == gid), None)
    p = wait_for(got, timeout, f"the plan of {gid}", period=0.005)
    return t_put, time.time(), float(p.planning_ms)


def run_trial(st: Stack, tr: Trial, goals: list[tuple[int, int]], quota_us: int, period_us: int,
              log: Callable[[str], None]) -> None:
    pids = [st.pid(p) for p in ONBOARD]
    rt_us = RT_CONTROLLER_US if tr.rt else RT_RUNTIME_US
    ctx = confined(pids, quota_us, period_us, rt_us) if tr.quota else contextlib.nullcontext(None)
    with ctx as c:
        if c is not None:
            tr.how = c.how
        saved = {**policies(st.pid("controller")), **policies(st.pid("planner"))}
        if tr.rt:
            procs.set_realtime(st.pid("controller"), tr.rt)
        if tr.planner_idle:
            set_idle(st.pid("planner"))
        try:
            time.sleep(1.0)  # the confinement settles
            with ProcSampler({p: st.pid(p) for p in ("controller", "planner")}) as sampler:
                for i, cell in enumerate(goals):
                    t0, t1, ms = _solve(st, cell, f"{tr.label}-{i}", timeout=300)
                    tr.windows.append((t0, t1 - END_MARGIN))
                    tr.solve_s.append(t1 - t0)
                    tr.planning_ms.append(ms)
                    log(f"{tr.label}: goal {i} solved in {t1 - t0:.2f} s (planning_ms {ms:.0f})")
                time.sleep(0.6)  # the last plan's adoption window, still confined
        finally:
            set_policies(saved)
    hz = clock_ticks()
    tr.cpu = {p: sampler.usage[p].cpu_percent(hz) for p in ("controller", "planner")}


def adoption_windows(tr: Trial) -> list[tuple[float, float]]:
    """Around each new plan's arrival (the controller decodes and adopts it): 0.3 s before to 0.5 s after."""
    return [(t1 + END_MARGIN - 0.3, t1 + END_MARGIN + 0.5) for _, t1 in tr.windows]


def trial_rows(tr: Trial, vehicle: Intervals, own: Intervals, adopt: Intervals) -> list[Row]:
    """The rows of one trial.  With fewer than :data:`MIN_SETPOINTS` setpoints inside the solves' windows
    (solves of a few tens of ms without a quota) the rate and the p99 are not judged: they read "too few"
    (a p99 of two intervals, one of them the immediate setpoint a new plan sends, says nothing)."""
    w = f"{tr.label}"
    p99 = vehicle.p99_ms
    many = vehicle.count >= MIN_SETPOINTS
    few = f"too few setpoints ({vehicle.count} in {vehicle.seconds:.1f} s)"
    return [
        Row(NAME, f"{w}: confinement", tr.how),
        Row(NAME, f"{w}: setpoint rate at the vehicle during the solves", vehicle.rate_hz if many else few,
            "Hz" if many else "", f">= {RATE_TARGET_HZ:g}",
            note=f"{verdict(vehicle.rate_hz, RATE_TARGET_HZ, upper=False)}; {vehicle.count} setpoints in "
            f"{vehicle.seconds:.1f} s" if many else f"not judged: fewer than {MIN_SETPOINTS}"),
        Row(NAME, f"{w}: setpoint interval at the vehicle, p50", vehicle.p50_ms, "ms"),
        Row(NAME, f"{w}: setpoint interval at the vehicle, p99", p99 if many else few, "ms" if many else "",
            f"<= {P99_TARGET_MS:g}", note=verdict(p99, P99_TARGET_MS) if many else
            f"not judged: fewer than {MIN_SETPOINTS}"),
        Row(NAME, f"{w}: setpoint interval at the vehicle, max", vehicle.max_ms, "ms",
            note=f"longest gap {vehicle.gap_ms:.0f} ms"),
        Row(NAME, f"{w}: controller's Setpoint stamps, p99 / max interval",
            f"{own.p99_ms:.1f} / {own.max_ms:.1f} ms"),
        Row(NAME, f"{w}: longest gap at the vehicle around a new plan's adoption (-0.3 s, +0.5 s)",
            adopt.gap_ms, "ms"),
        Row(NAME, f"{w}: planner solve, goal put -> Plan, median of {len(tr.solve_s)}",
            float(np.median(tr.solve_s)), "s", note=f"max {max(tr.solve_s):.2f} s; planning_ms median "
            f"{float(np.median(tr.planning_ms)):.0f}"),
        Row(NAME, f"{w}: controller CPU", tr.cpu["controller"], "% of a core"),
        Row(NAME, f"{w}: planner CPU", tr.cpu["planner"], "% of a core"),
    ]


def run(size: int = 2000, runs: int = 2, goals: int = 4, quota_us: int = 25_000, period_us: int = 100_000,
        reference: bool = True, controller_rt: int | None = CONTROLLER_RT, planner_idle: bool = True,
        seed: int = 3,
        log: Callable[[str], None] = print) -> list[Row]:
    if os.geteuid() != 0:
        return [Row(NAME, "starved CPU", "skipped: needs root (cgroups)")]
    tmp = Path(tempfile.mkdtemp(prefix="bench-starved-"))
    occ = make_map(size, seed, tmp / "map.npy")
    start = (3, 3)
    trials = ([Trial("no quota", False)] if reference else [])
    share = f"{100 * quota_us / period_us:g} % of a core"
    trials += [Trial(f"quota {share}, run {i + 1}", True) for i in range(runs)]
    if planner_idle:
        trials.append(Trial("quota, planner SCHED_IDLE", True, planner_idle=True))
    if controller_rt:
        trials += [Trial(f"quota, controller SCHED_FIFO {controller_rt}, run {i + 1}", True, controller_rt)
                   for i in range(runs)]
    log(f"map {size}x{size}: choosing {1 + goals * len(trials)} reachable far goals")
    cells = far_goals(occ, start, 1 + goals * len(trials), seed)
    (tmp / "starved.toml").write_text(
        '[map]\nfile = "map.npy"\ncell_size = 1.0\n\n[vehicle]\nstart = [3.0, 3.0]\nspeed = 1.0\n'
        'max_speed = 2.0\n\n[current]\nmodel = "uniform"\nspeed = 0.0\ndirection_deg = 0.0\n')
    st = Stack(tmp, tmp / "starved.toml")
    tap_port = free_port(socket.SOCK_DGRAM)
    st.extra["sim"] = ["--mavlink", f"udpout:127.0.0.1:{tap_port}"]
    stamps_file = tmp / "vehicle_setpoints.txt"
    rows: list[Row] = []
    load0 = os.getloadavg()[0]
    with Child(_tap, tap_port, st.mavlink_port, str(stamps_file)) as tap:
        try:
            st.start_all()
            for p in (tap.proc.pid, st.pid("sim")):  # the instrument and the vehicle keep time
                procs.set_realtime(p or 0, VEHICLE_RT)
            st.connect()
            st.wait_alive(timeout=240)
            st.wait_nav(timeout=60)
            _, t1, _ = _solve(st, cells[0], "under-way", timeout=300)
            wait_for(lambda: len([s for s in read_stamps(stamps_file) if s > t1]) > 40, 30,
                     "setpoints of the first goal at the vehicle")
            log(f"under way to {cells[0]}; {len(trials)} trials of {goals} goals")
            for k, tr in enumerate(trials):
                run_trial(st, tr, cells[1 + k * goals: 1 + (k + 1) * goals], quota_us, period_us, log)
                veh = interval_stats(read_stamps(stamps_file), tr.windows)
                own = interval_stats([sp.stamp for _, sp in st.rec.snapshot("setpoints")], tr.windows)
                adopt = interval_stats(read_stamps(stamps_file), adoption_windows(tr))
                rows += trial_rows(tr, veh, own, adopt)
                log(f"{tr.label}: {veh.rate_hz:.1f} Hz, p99 {veh.p99_ms:.0f} ms, max {veh.max_ms:.0f} ms "
                    f"({tr.how})")
            st.check_running()
        finally:
            st.close()
            st.stop_all()
    rows.append(Row(NAME, "the machine's 1-min load average at the start / the end",
                    f"{load0:.2f} / {os.getloadavg()[0]:.2f}", note=f"{os.cpu_count()} CPUs"))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    ap.add_argument("--size", type=int, default=2000)
    ap.add_argument("--runs", type=int, default=2, help="trials under the quota")
    ap.add_argument("--goals", type=int, default=4, help="solves per trial")
    ap.add_argument("--quota-us", type=int, default=25_000)
    ap.add_argument("--period-us", type=int, default=100_000)
    ap.add_argument("--no-reference", action="store_true", help="skip the trial without a quota")
    ap.add_argument("--controller-rt", type=int, default=CONTROLLER_RT, metavar="PRIO",
                    help="also the quota trials with the controller at SCHED_FIFO PRIO (0: none; "
                         "default %(default)s)")
    ap.add_argument("--no-planner-idle", action="store_true", help="skip the trial with the planner at "
                    "SCHED_IDLE")
    ap.add_argument("--markdown", action="store_true")
    ns = ap.parse_args(argv)
    rows = run(ns.size, ns.runs, ns.goals, ns.quota_us, ns.period_us, not ns.no_reference,
               ns.controller_rt or None, not ns.no_planner_idle)
    print(rows_table(rows, ns.markdown))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
