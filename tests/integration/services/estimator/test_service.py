"""The estimator service as a process, driven only through Zenoh.

The test opens an in-process Zenoh peer listening on a free loopback port (multicast scouting
off), starts ``python -m services.estimator --mode peer --connect <that endpoint>``, feeds it
NavState at 20 Hz and reads CurrentEstimate, events and status back. Stopped with SIGINT.
"""

from __future__ import annotations

import math
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

import pytest
import zenoh

from deploy import procs
from protocol import keys
from protocol.codec import decode, encode
from protocol.messages import CurrentEstimate, Event, NavState, Status
from tests.support.peer import listening_peer

pytestmark = pytest.mark.process

ROOT = Path(__file__).resolve().parents[4]
VEHICLE = "itest"
CURRENT = (0.3, -0.4)  # [m/s] the true current of the test
T = TypeVar("T")


def _wait(q: queue.Queue[T], pred: Callable[[T], bool], timeout: float, what: str) -> T:
    """The first item of ``q`` satisfying ``pred`` before ``timeout`` [s], else fail."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        try:
            item = q.get(timeout=left)
        except queue.Empty:
            break
        if pred(item):
            return item
    pytest.fail(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture()
def peer() -> Iterator[tuple[zenoh.Session, str]]:
    with listening_peer() as p:
        yield p


@pytest.fixture()
def estimator(peer: tuple[zenoh.Session, str], tmp_path: Path) -> Iterator[subprocess.Popen[bytes]]:
    _, endpoint = peer
    log = open(tmp_path / "estimator.log", "wb")
    proc = subprocess.Popen(
        [sys.executable, "-m", "services.estimator", "--mode", "peer", "--connect", endpoint,
         "--vehicle", VEHICLE, "--rate", "10", "--stale", "1.0"],
        cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
    try:
        yield proc
    finally:
        procs.stop(proc, 10.0)
        log.close()


def test_estimator_service_end_to_end(peer: tuple[zenoh.Session, str],
                                      estimator: subprocess.Popen[bytes]) -> None:
    session, _ = peer
    estimates: queue.Queue[CurrentEstimate] = queue.Queue(maxsize=10_000)
    events: queue.Queue[Event] = queue.Queue(maxsize=10_000)
    session.declare_subscriber(keys.current(VEHICLE), lambda s: estimates.put_nowait(
        decode(CurrentEstimate, bytes(s.payload.to_bytes()))))
    session.declare_subscriber(keys.event(VEHICLE), lambda s: events.put_nowait(
        decode(Event, bytes(s.payload.to_bytes()))))
    nav_pub = session.declare_publisher(keys.nav(VEHICLE))

    # 1. it comes up and publishes (invalid) estimates before any navigation
    first = _wait(estimates, lambda e: True, 30.0, "the first CurrentEstimate")
    assert not first.valid and first.samples == 0

    # 2. fed at 20 Hz, it converges to the true current: v_ground = v_water + current
    stop = threading.Event()

    def feed() -> None:
        k = 0
        while not stop.wait(0.05) and k < 2000:
            k += 1
            a = 0.3 * k * 0.05
            w = (math.cos(a), math.sin(a))
            nav = NavState(stamp=time.time(), position=(0.0, 0.0),
                           velocity=(w[0] + CURRENT[0], w[1] + CURRENT[1]),
                           water_velocity=w, armed=True, mode="GUIDED")
            nav_pub.put(encode(nav))

    feeder = threading.Thread(target=feed, daemon=True)
    feeder.start()
    try:
        good = _wait(estimates,
                     lambda e: e.valid and e.samples > 20 and math.dist(e.velocity, CURRENT) < 0.05,
                     20.0, "a valid estimate within 0.05 m/s of the true current")
        assert max(good.sigma) < 0.1
        assert good.source == "dvl"  # a vehicle-reported water velocity counts as the DVL's
        assert good.covariance is not None and math.isclose(good.covariance[0][0], good.sigma[0] ** 2)

        # 3. a malformed message does not stop it; it says so in a warning event
        nav_pub.put(b"\xc1 not msgpack")
        ev = _wait(events, lambda e: e.kind == "warning" and "NavState" in e.message, 10.0,
                   "a warning about the malformed NavState")
        assert ev.source == "estimator"

        # 4. status answers with the counters
        replies = list(session.get(keys.status(VEHICLE, "estimator"), timeout=5.0))
        st = decode(Status, bytes(replies[0].ok.payload.to_bytes()))
        assert st.details["samples"] > 20 and st.details["bad_messages"] >= 1
        assert st.details["last_nav_age_s"] < 1.0
    finally:
        stop.set()
        feeder.join(timeout=5)

    # 5. without navigation: invalid after --stale, sigma grows
    last_valid = _wait(estimates, lambda e: e.valid, 5.0, "one more valid estimate")
    stale = _wait(estimates, lambda e: not e.valid, 10.0, "an invalid estimate after 1 s without data")
    assert stale.samples >= last_valid.samples and stale.source == "none"
    later = _wait(estimates, lambda e: e.stamp > stale.stamp + 0.5, 5.0, "a later estimate")
    assert later.sigma[0] > stale.sigma[0] > last_valid.sigma[0]
    assert estimator.poll() is None  # still running

    # 6. SIGINT stops it cleanly
    estimator.send_signal(signal.SIGINT)
    assert estimator.wait(timeout=10) == 0


def test_calibrate_subcommand_and_bad_options(tmp_path: Path) -> None:
    """``python -m services.estimator calibrate`` is the calibration tool; a bad option or model
    file is refused with a clear message."""
    out = tmp_path / "model.toml"
    samples = ROOT / "tests" / "data" / "ardusub" / "calibration_samples.jsonl"
    r = subprocess.run([sys.executable, "-m", "services.estimator", "calibrate", "--refit", str(samples),
                        "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    from services.estimator import thrust_model as tm
    assert tm.load(str(out)).fitted[:2] == (True, True)
    r = subprocess.run([sys.executable, "-m", "services.estimator", "--semantics", "sideways"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--semantics" in r.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("[thrust]\nmax = -1\n")
    r = subprocess.run([sys.executable, "-m", "services.estimator", "--model", str(bad), "--connect",
                        "tcp/127.0.0.1:9"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "thrust model" in (r.stderr + r.stdout)
