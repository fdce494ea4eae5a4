"""The DVL end to end over real TCP and a real router: the simulator's DVL A50 (``--dvl-port``),
the DVL client (``python -m services.dvl``) through a TCP relay the test can cut, and a Zenoh
router, each a process on loopback stopped by its pid.

What must hold: Dvl messages arrive at the DVL's rate and their bottom velocity is the simulator's
true velocity over ground; cutting the TCP link is announced (``dvl`` event ``link_lost``) and
restoring it too (``link_restored``), and the reports resume; a lost bottom lock is announced
(``lock_lost``, ``lock_regained``: another client narrows the DVL's range mode); the client's
status counts it all. And a DVL that sends garbage
(a test's own TCP server) costs only its bad lines: counted, the good ones published.
"""

from __future__ import annotations

import contextlib
import json
import math
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from bench.support.harness import query_status, scenario_toml, wait_for
from deploy import procs
from protocol import dvl as wl
from protocol import keys
from protocol.bus import subscribe_decoded
from protocol.messages import Dvl, Event, Status, Truth
from protocol.net import free_port
from tests.support.peer import listening_peer

pytestmark = pytest.mark.process

ROOT = Path(__file__).resolve().parents[4]
VEHICLE = "dvltest"
CURRENT = 0.4  # [m/s] towards 90 deg (east): the drifting vehicle's velocity over ground


class Relay:
    """A TCP relay 127.0.0.1:port -> 127.0.0.1:upstream whose link the test cuts and restores."""

    def __init__(self, upstream: int) -> None:
        self.upstream = upstream
        self.port = free_port()
        self.lock = threading.Lock()
        self.socks: list[socket.socket] = []
        self.threads: list[threading.Thread] = []
        self.listener: socket.socket | None = None
        self.frozen = False  # a silent link: bytes are swallowed, the connections stay open
        self.restore()

    def restore(self) -> None:
        self.listener = wait_for(self._bind, 10.0, f"port {self.port} free again")
        self.listener.settimeout(0.2)
        t = threading.Thread(target=self._accept, args=(self.listener,), daemon=True)
        t.start()
        self.threads.append(t)

    def _bind(self) -> socket.socket | None:
        try:
            return socket.create_server(("127.0.0.1", self.port))
        except OSError:
            return None

    def cut(self) -> None:
        with self.lock:
            lst, self.listener = self.listener, None
            socks, self.socks = self.socks, []
        if lst is not None:
            lst.close()
        for s in socks:
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)
            s.close()

    def close(self) -> None:
        self.cut()
        for t in self.threads:
            t.join(timeout=5.0)

    def _accept(self, lst: socket.socket) -> None:
        while True:
            try:
                a, _ = lst.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            try:
                b = socket.create_connection(("127.0.0.1", self.upstream), timeout=2.0)
            except OSError:
                a.close()
                continue
            with self.lock:
                self.socks += [a, b]
            for src, dst in ((a, b), (b, a)):
                t = threading.Thread(target=self._pump, args=(src, dst), daemon=True)
                t.start()
                self.threads.append(t)

    def _pump(self, src: socket.socket, dst: socket.socket) -> None:
        src.settimeout(0.2)
        while True:
            try:
                data = src.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            if not data:
                with contextlib.suppress(OSError):
                    dst.shutdown(socket.SHUT_WR)
                return
            if self.frozen:
                continue
            try:
                dst.sendall(data)
            except OSError:
                return


def _listening(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
    except OSError:
        return False
    return True


@pytest.fixture()
def stack(tmp_path: Path) -> Iterator[tuple[zenoh.Session, Relay, str]]:
    router = f"tcp/127.0.0.1:{free_port()}"
    dvl_port = free_port()
    sc = tmp_path / "dvl.toml"
    sc.write_text(scenario_toml(size=[30, 30], obstacles=[], start=[10.0, 10.0], current_speed=CURRENT,
                                direction_deg=90.0, extra="[sim]\ndepth = 2.0\nseafloor_depth = 6.0\n"))
    logs = {n: open(tmp_path / f"{n}.log", "wb") for n in ("router", "sim", "dvl")}
    children: list[subprocess.Popen[bytes]] = []
    relay: Relay | None = None

    def start(name: str, *args: str) -> None:
        children.append(subprocess.Popen([sys.executable, "-m", *args], cwd=ROOT, stdout=logs[name],
                                         stderr=subprocess.STDOUT))

    try:
        start("router", "deploy.router", "--listen", router)
        start("sim", "sim", "--scenario", str(sc), "--mavlink", f"udpout:127.0.0.1:{free_port()}",
              "--connect", router, "--vehicle", VEHICLE, "--dvl-port", str(dvl_port))
        relay = Relay(dvl_port)
        start("dvl", "services.dvl", "--host", "127.0.0.1", "--port", str(relay.port), "--silence", "1.5",
              "--connect", router, "--vehicle", VEHICLE)
        port = int(router.rsplit(":", 1)[1])
        wait_for(lambda: _listening(port), 30.0, "the router's port")
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps("client"))
        conf.insert_json5("connect/endpoints", json.dumps([router]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        with zenoh.open(conf) as session:
            yield session, relay, str(dvl_port)
    finally:
        for p in reversed(children):
            procs.stop(p, 10.0)
        if relay is not None:
            relay.close()
        for f in logs.values():
            f.close()


def test_dvl_reports_the_true_velocity_and_survives_a_cut_link(
        stack: tuple[zenoh.Session, Relay, str]) -> None:
    session, relay, dvl_port = stack
    lock = threading.Lock()
    dvls: list[Dvl] = []
    truths: list[Truth] = []
    events: list[Event] = []
    subs = [subscribe_decoded(session, keys.dvl(VEHICLE), Dvl, dvls.append, lock=lock),
            subscribe_decoded(session, keys.truth(VEHICLE), Truth, truths.append, lock=lock),
            subscribe_decoded(session, keys.event(VEHICLE), Event, events.append, lock=lock)]

    def dvl_events(state: str) -> list[Event]:
        with lock:
            return [e for e in events if e.kind == "dvl" and e.data.get("state") == state]

    # 1. reports arrive; once the drifting vehicle has settled, bottom track = truth over ground
    wait_for(lambda: len(dvls) >= 5, 60.0, "the first Dvl reports")
    wait_for(lambda: truths and abs(truths[-1].velocity[1] - CURRENT) < 0.01, 60.0,
             "the vehicle drifting with the current")
    n0 = len(dvls)
    wait_for(lambda: len(dvls) >= n0 + 20, 20.0, "20 more Dvl reports")
    with lock:
        window = dvls[n0:]
        truth_v = [t.velocity for t in truths[-40:]]
    assert all(m.valid and m.tracking == "bottom" and m.bottom_velocity is not None for m in window)
    assert all(m.altitude is not None and abs(m.altitude - 4.0) < 1e-6 for m in window)  # 6 m floor, 2 m deep
    mean = [sum(m.bottom_velocity[i] for m in window) / len(window) for i in range(3)]  # type: ignore[index]
    true = [sum(v[i] for v in truth_v) / len(truth_v) for i in range(2)]
    # the vehicle keeps heading 0 while it drifts: the DVL frame is NED
    assert math.dist(mean[:2], true) < 0.01, (mean, true)
    assert abs(mean[2]) < 0.01
    assert all(0.0 < m.fom < 0.01 and m.covariance is not None for m in window)
    rate = (len(window) - 1) / sum(m.dt for m in window[1:])
    assert 4.5 < rate < 6.5, rate  # A50 range mode 2 (1.5-14 m): 5-6 Hz

    def status() -> Status | None:
        return query_status(session, VEHICLE, "dvl", timeout=2.0)

    # (the client may have connected to the relay before the simulator's DVL listened: a loss then)
    before = wait_for(status, 10.0, "the DVL client's status").details
    n_lost, n_restored = len(dvl_events("link_lost")), len(dvl_events("link_restored"))
    assert before["link_losses"] == n_lost and before["connections"] >= n_lost + 1, before

    # 2. the link goes silent (connection open, nothing comes): lost after --silence 1.5 s
    t_cut, mono_cut = time.time(), time.monotonic()
    relay.frozen = True
    lost = wait_for(lambda: dvl_events("link_lost")[n_lost:], 10.0, "the link_lost event")
    assert lost[0].level == "warning" and "nothing received" in lost[0].message
    assert 1.4 < time.monotonic() - mono_cut < 4.0
    relay.frozen = False
    restored = wait_for(lambda: dvl_events("link_restored")[n_restored:], 15.0, "the link_restored event")[0]
    with lock:
        during = [m.stamp for m in dvls if t_cut + 0.2 < m.stamp < restored.stamp - 0.2]
    assert not during, during  # nothing published while the link was down

    # 3. the link is cut (connections reset, nobody listening): lost at once, retried, restored
    relay.cut()
    wait_for(lambda: dvl_events("link_lost")[n_lost + 1:], 10.0, "the second link_lost event")
    relay.restore()
    wait_for(lambda: dvl_events("link_restored")[n_restored + 1:], 15.0, "the second link_restored event")
    with lock:
        n_back = len(dvls)
    wait_for(lambda: len(dvls) >= n_back + 5, 15.0, "Dvl reports after the link came back")

    # 4. bottom lock lost: another client of the DVL (as its web GUI would) restricts its range mode
    # to 0.05-0.6 m, 4 m above the seafloor; announced once, and its return once set back to auto
    assert not dvl_events("lock_lost")
    with socket.create_connection(("127.0.0.1", int(dvl_port)), timeout=5.0) as gui:
        gui.settimeout(5.0)
        parser = wl.Parser()

        def answer(command: wl.Command) -> wl.Response:
            gui.sendall(wl.encode(command))
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                for r in parser.feed(gui.recv(65536)):
                    if isinstance(r, wl.Response) and r.response_to == command.command:
                        return r
            raise AssertionError(f"no answer to {command.command}")

        assert answer(wl.set_config(range_mode="=0")).success
        lost_lock = wait_for(lambda: dvl_events("lock_lost"), 10.0, "the lock_lost event")
        assert lost_lock[0].level == "warning"
        assert answer(wl.set_config(range_mode="auto")).success
        regained = wait_for(lambda: dvl_events("lock_regained"), 10.0, "the lock_regained event")
    assert len(dvl_events("lock_lost")) == 1 and len(regained) == 1
    with lock:
        unlocked = [m for m in dvls if not m.valid]
    # the reports without lock went out as such, between the two events (stamped at their time of validity)
    assert unlocked and all(m.bottom_velocity is None and m.altitude is None for m in unlocked)
    assert lost_lock[0].stamp >= unlocked[0].stamp and unlocked[-1].stamp < regained[0].stamp

    st = wait_for(status, 10.0, "the DVL client's status")
    assert st.details["link_losses"] == n_lost + 2, st.details
    assert st.details["connections"] >= before["connections"] + 2, st.details
    assert st.details["bad_lines"] == 0
    assert st.details["device_config"]["range_mode"] == "auto"
    for s in subs:
        s.undeclare()


def test_garbage_from_the_dvl_is_counted_and_the_client_goes_on(tmp_path: Path) -> None:
    from tests.unit.protocol.test_dvl import POSITION, VELOCITY

    server = socket.create_server(("127.0.0.1", 0))
    server.settimeout(30.0)
    port = server.getsockname()[1]
    log = open(tmp_path / "dvl.log", "wb")
    with listening_peer() as (session, endpoint):
        lock = threading.Lock()
        dvls: list[Dvl] = []
        sub = subscribe_decoded(session, keys.dvl(VEHICLE), Dvl, dvls.append, lock=lock)
        proc = subprocess.Popen([sys.executable, "-m", "services.dvl", "--host", "127.0.0.1", "--port",
                                 str(port), "--mode", "peer", "--connect", endpoint, "--vehicle", VEHICLE],
                                cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        try:
            conn, _ = server.accept()
            with conn:
                commands = conn.recv(4096)
                assert commands == b'{"command":"get_config"}\n'  # --tracking keep: nothing set
                good = VELOCITY.encode() + b"\n"
                stream = (good + b"\xff\xfe not json\n" + b'{"type": "velocity", "vx": "fast"}\n'
                          + b"[1, 2, 3]\n" + POSITION.encode() + b"\n" + b"x" * 20_000 + b"\n" + good)
                for i in range(0, len(stream), 700):  # in pieces, as TCP may deliver it
                    conn.sendall(stream[i:i + 700])

                def status() -> dict | None:  # type: ignore[type-arg]
                    st = query_status(session, VEHICLE, "dvl", timeout=2.0)
                    return None if st is None else st.details

                st = wait_for(lambda: (s := status()) is not None and s["published"] == 2 and s, 20.0,
                              "both good reports published")
                assert st["bad_lines"] == 3 and st["truncated_lines"] == 1 and st["lines"] == 6
                assert st["reports"] == {"velocity": 2, "position_local": 1}
                # the status's count and the samples reach this session by different ways: a status that
                # says 2 may come before the second sample does
                wait_for(lambda: len(dvls) >= 2, 10.0, "both reports at the subscriber")
                with lock:
                    assert len(dvls) == 2 and dvls[1].position is not None  # the DR report rode along
                assert proc.poll() is None  # still running
        finally:
            sub.undeclare()
            procs.stop(proc, 10.0)
            server.close()
            log.close()
