"""A shore router and a vehicle router in two network namespaces joined by a veth pair, linked
by Zenoh (docs/deployment.md): the vehicle's router (deploy/zenohd-vehicle.json5) dials the
shore router (deploy/zenohd-shore.json5) over its uplink ``tether0``; the vehicle's planner,
estimator, controller and simulator run beside it in the vehicle namespace.

A shore client sends the goal; shore-side telemetry arrives downsampled; a put on a key the
shore may not write never reaches the vehicle; the uplink is cut mid-mission (``ip link set
tether0 down``): the vehicle keeps flying its plan (seen by a client inside the vehicle
namespace) and the shore sees nothing; the uplink is restored and shore telemetry resumes
within 2 s; the mission completes.

Private 10.x addresses exist only inside the two namespaces (names unique per run, deleted in a
finally); every process is started with ``ip netns exec`` (which execs: the pid is the
process's own) and stopped by its pid. Skipped where namespaces cannot be made.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import pytest

from bench.support.harness import ROOT, scenario_toml, wait_for
from deploy import procs
from deploy.launch_children import child_commands
from protocol import keys
from protocol.scenario import load_scenario

pytestmark = pytest.mark.sitl

V = "uuv1"
UPLINK = "tether0"  # the vehicle's uplink interface, as named in deploy/zenohd-vehicle.json5
PORT = 7447  # inside fresh namespaces every port is free
START, GOAL = [2.0, 4.0], [18.0, 4.0]
CUT_S = 4.0  # [s] longer than the 2 s lease: both routers drop the link and the vehicle redials


def ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=15)


def must(*args: str) -> None:
    r = ip(*args)
    assert r.returncode == 0, f"ip {' '.join(args)}: {r.stderr.strip()}"


@dataclass
class Net:
    vehicle_ns: str
    shore_ns: str
    shore_addr: str
    vehicle_addr: str


@pytest.fixture
def net() -> Iterator[Net]:
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command (iproute2): cannot make network namespaces")
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root (ip netns add)")
    tag = f"{os.getpid() % 100000}{random.randrange(16 ** 4):04x}"
    n = Net(f"uuvt-veh-{tag}", f"uuvt-shore-{tag}", "", "")
    a, b = random.randrange(1, 255), random.randrange(0, 64) * 4
    n.shore_addr, n.vehicle_addr = f"10.{a}.{b}.1", f"10.{a}.{b}.2"
    made: list[str] = []
    try:
        for ns in (n.vehicle_ns, n.shore_ns):
            r = ip("netns", "add", ns)
            if r.returncode != 0:
                pytest.skip(f"cannot make a network namespace here: {r.stderr.strip()}")
            made.append(ns)
        r = ip("link", "add", f"v{tag}", "type", "veth", "peer", "name", f"s{tag}")
        if r.returncode != 0:
            pytest.skip(f"cannot make a veth pair here: {r.stderr.strip()}")
        must("link", "set", f"v{tag}", "netns", n.vehicle_ns)
        must("link", "set", f"s{tag}", "netns", n.shore_ns)
        must("-n", n.vehicle_ns, "link", "set", f"v{tag}", "name", UPLINK)
        must("-n", n.shore_ns, "link", "set", f"s{tag}", "name", "uplink0")
        must("-n", n.vehicle_ns, "addr", "add", f"{n.vehicle_addr}/30", "dev", UPLINK)
        must("-n", n.shore_ns, "addr", "add", f"{n.shore_addr}/30", "dev", "uplink0")
        for ns, dev in ((n.vehicle_ns, UPLINK), (n.shore_ns, "uplink0")):
            must("-n", ns, "link", "set", "lo", "up")
            must("-n", ns, "link", "set", dev, "up")
        yield n
    finally:
        for ns in made:  # deleting a namespace deletes its end of the veth pair, and so the pair
            ip("netns", "del", ns)
        if ip("link", "show", f"v{tag}").returncode == 0:  # made, but never moved into its namespace
            ip("link", "del", f"v{tag}")


class Procs:
    """Child processes in namespaces, each stopped by its pid."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.logs: dict[str, IO[bytes]] = {}

    def start(self, name: str, ns: str, cmd: list[str]) -> subprocess.Popen[bytes]:
        log = open(self.tmp / f"{name}.log", "wb")
        self.logs[name] = log
        p = subprocess.Popen(["ip", "netns", "exec", ns, *cmd], cwd=ROOT, stdout=log,
                             stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.procs[name] = p
        return p

    def check(self) -> None:
        for name, p in self.procs.items():
            if p.poll() is not None:
                raise AssertionError(f"{name} exited {p.returncode}:\n"
                                     + (self.tmp / f"{name}.log").read_text(errors="replace")[-3000:])

    def stop_all(self) -> None:
        for p in reversed(list(self.procs.values())):
            procs.interrupt(p)
        for name, p in reversed(list(self.procs.items())):
            procs.reap(p, 10.0)
            self.logs[name].close()


class Probe:
    """``python -m tests.support.netprobe`` in a namespace: its JSON lines, its commands."""

    def __init__(self, name: str, ns: str, endpoint: str, tmp: Path) -> None:
        self.name = name
        self.lines: list[dict[str, Any]] = []
        self.lock = threading.Lock()
        self.err = open(tmp / f"{name}.log", "wb")
        self.proc = subprocess.Popen(
            ["ip", "netns", "exec", ns, sys.executable, "-m", "tests.support.netprobe",
             "--connect", endpoint, "--vehicle", V],
            cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.err,
            env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for raw in self.proc.stdout:
            try:
                line = json.loads(raw)
            except ValueError:
                continue
            with self.lock:
                self.lines.append(line)

    def of(self, kind: str, since: float = 0.0) -> list[dict[str, Any]]:
        with self.lock:
            return [ln for ln in self.lines if ln["kind"] == kind and ln["t"] >= since]

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write((command + "\n").encode())
        self.proc.stdin.flush()

    def alive(self) -> set[str]:
        up: set[str] = set()
        for ln in self.of("alive"):
            (up.add if ln["up"] else up.discard)(ln["name"])
        return up

    def event(self, kind: str, goal_id: str) -> dict[str, Any] | None:
        return next((e for e in self.of("event") if e["event"] == kind and e["goal_id"] == goal_id), None)

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                self.send("quit")
                self.proc.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=10)
        self.reader.join(timeout=5)
        self.err.close()


def rate(samples: list[dict[str, Any]], t0: float, t1: float) -> float:
    return len([s for s in samples if t0 <= s["t"] <= t1]) / (t1 - t0)


def test_goal_from_shore_cut_uplink_and_telemetry_back(net: Net, tmp_path: Path, record_property) -> None:
    path = tmp_path / "scenario.toml"
    path.write_text(scenario_toml(size=[21, 9], obstacles=[], start=START, current_speed=0.2,
                                  direction_deg=90.0))
    local = f"tcp/127.0.0.1:{PORT}"
    services = dict(child_commands(load_scenario(path), endpoint=local, vehicle=V, mavlink_port=14550,
                                   listen=None, state_dir=tmp_path))
    py = [sys.executable, "-m"]
    children = Procs(tmp_path)
    probes: list[Probe] = []
    try:
        children.start("shore-router", net.shore_ns, py + [
            "deploy.router", "--config", str(ROOT / "deploy" / "zenohd-shore.json5"),
            "--listen", f"tcp/{net.shore_addr}:{PORT}", "--listen", local])
        children.start("vehicle-router", net.vehicle_ns, py + [
            "deploy.router", "--config", str(ROOT / "deploy" / "zenohd-vehicle.json5"),
            "--listen", local, "--connect", f"tcp/{net.shore_addr}:{PORT}"])
        for name in ("planner", "estimator", "controller", "sim"):
            extra = ["--ekf-delay", "0.5"] if name == "sim" else []
            children.start(name, net.vehicle_ns, services[name] + extra)
        shore = Probe("shore-probe", net.shore_ns, local, tmp_path)
        probes.append(shore)
        onboard = Probe("vehicle-probe", net.vehicle_ns, local, tmp_path)
        probes.append(onboard)

        def up() -> bool:
            children.check()
            return {"planner", "estimator", "controller", "sim"} <= shore.alive() and bool(shore.of("nav"))
        wait_for(up, 90, "the vehicle's services and navigation seen on the shore side", period=0.1)
        t_up = time.monotonic()
        wait_for(lambda: time.monotonic() - t_up > 2.0, 5, "2 s of telemetry")  # and the EKF (0.5 s)
        t_rate = time.monotonic()
        shore_hz, onboard_hz = (rate(shore.of("nav"), t_up, t_rate), rate(onboard.of("nav"), t_up, t_rate))

        # a key the shore may not write: the vehicle's router drops it on the uplink
        shore.send(f"put {keys.plan(V)}")
        shore.send(f"goal {GOAL[0]} {GOAL[1]} shore-goal")
        wait_for(lambda: any(s.get("goal_id") == "shore-goal" for s in shore.of("sent")), 10, "the goal sent")
        wait_for(lambda: any(s["goal_id"] == "shore-goal" for s in onboard.of("setpoint")), 30,
                 "setpoints for the shore's goal on the vehicle")
        wait_for(lambda: shore.event("goal_accepted", "shore-goal"), 10, "goal_accepted on the shore side")
        assert not [s for s in onboard.of("sample") if s["marker"]], "the shore's plan reached the vehicle"

        # mid-mission: cut the uplink
        wait_for(lambda: (n := onboard.of("nav")) and n[-1]["position"][0] >= START[0] + 3.0, 30,
                 "the vehicle 3 m into the mission")
        t_down = time.monotonic()
        must("-n", net.vehicle_ns, "link", "set", UPLINK, "down")
        pos_down = onboard.of("nav")[-1]["position"]
        wait_for(lambda: time.monotonic() - t_down > CUT_S, CUT_S + 2, "the cut")
        children.check()
        t_restore = time.monotonic()
        must("-n", net.vehicle_ns, "link", "set", UPLINK, "up")
        pos_restore = onboard.of("nav")[-1]["position"]
        back = wait_for(lambda: shore.of("nav", since=t_restore), 15, "shore telemetry after the restore")
        resume_s = back[0]["t"] - t_restore
        record_property("shore_telemetry_resume_s", round(resume_s, 3))
        record_property("shore_nav_hz", round(shore_hz, 2))
        record_property("vehicle_nav_hz", round(onboard_hz, 2))

        wait_for(lambda: children.check() or onboard.event("goal_reached", "shore-goal"), 60,
                 "goal_reached on the vehicle")
        wait_for(lambda: shore.event("goal_reached", "shore-goal"), 10, "goal_reached on the shore side")

        # the cut was real: nothing reached the shore while the uplink was down ...
        during = [s for s in shore.of("nav") if t_down + 0.3 <= s["t"] <= t_restore]
        assert not during, f"{len(during)} nav samples crossed a downed uplink"
        # ... while the vehicle kept flying its plan, its navigation flowing onboard at full rate
        cut_nav = [s for s in onboard.of("nav") if t_down <= s["t"] <= t_restore]
        assert len(cut_nav) >= 0.7 * 20 * CUT_S, len(cut_nav)
        assert pos_restore[0] - pos_down[0] >= 2.0, (pos_down, pos_restore)
        # the shore saw the vehicle's services go (after the 2 s lease) and come back
        ctl = [a for a in shore.of("alive", since=t_down) if a["name"] == "controller"]
        gone_t = [a["t"] for a in ctl if not a["up"]]
        back_t = [a["t"] for a in ctl if a["up"] and a["t"] > t_restore]
        assert gone_t and t_down + 1.0 <= gone_t[0] <= t_restore, (t_down, gone_t, t_restore)
        record_property("shore_sees_services_gone_s", round(gone_t[0] - t_down, 3))
        assert back_t, "the controller's token did not come back on the shore side"
        # setpoints of the shore's goal seen on the shore side, before and after the cut
        sps = [sp["t"] for sp in shore.of("setpoint") if sp["goal_id"] == "shore-goal"]
        assert any(t < t_down for t in sps) and any(t > t_restore for t in sps)
        # telemetry back within 2 s of the restore
        assert resume_s < 2.0, resume_s
        # downsampling on the uplink (5 Hz), none onboard (20 Hz)
        assert onboard_hz >= 15.0 and shore_hz <= 6.0, (onboard_hz, shore_hz)
        assert shore_hz >= 2.0, shore_hz
    finally:
        for pr in probes:
            pr.stop()
        children.stop_all()
