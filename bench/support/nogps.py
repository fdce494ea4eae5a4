"""What the flights without GPS share (tests/ardusub/test_ardusub_nogps.py, bench/bench_nogps.py): the
launcher with ArduSub SITL on the project's physics and EKF3 on the simulated DVL, its router's port,
and the EKF's horizontal error against the truth (docs/dvl.md, "Flying without GPS")."""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import zenoh

from bench.support.harness import ROOT
from deploy import procs
from protocol.bus import BusConfig, open_session
from protocol.messages import NavState, Truth
from protocol.net import free_port


def launch(port: int, vehicle: str, scenario: Path, log_dir: Path, out: IO[bytes],
           extra: Sequence[str] = ()) -> subprocess.Popen[bytes]:
    """``deploy.launch --sitl ardusub --physics json --no-gps`` with its router on ``port``, its
    output in ``out`` and the services' logs in ``log_dir``; ``extra``: more launcher options."""
    return subprocess.Popen([sys.executable, "-m", "deploy.launch", "--port", str(port), "--vehicle", vehicle,
                             "--scenario", str(scenario), "--sitl", "ardusub", "--physics", "json",
                             "--no-gps", *extra, "--log-dir", str(log_dir)],
                            cwd=ROOT, stdout=out, stderr=subprocess.STDOUT,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})


def wait_listening(port: int, proc: subprocess.Popen[bytes], timeout: float) -> None:
    """Until the launcher's router accepts on 127.0.0.1:``port``; RuntimeError when the launcher
    exits first or ``timeout`` [s] passes."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError("the launcher exited before its router listened")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.1)  # polled against the deadline
    raise RuntimeError(f"no router on 127.0.0.1:{port} after {timeout} s")


def ekf_error(nav: NavState, truths: Sequence[Truth]) -> tuple[float, Truth]:
    """The horizontal distance [m] of ``nav``'s (the EKF's) position from the Truth nearest it in
    time, and that Truth (``truths`` not empty)."""
    truth = min(truths, key=lambda t: abs(t.stamp - nav.stamp))
    return math.dist(nav.position[:2], truth.position[:2]), truth


@dataclass
class Launched:
    """The launcher's process, a session on its router, and the subscribers to undeclare at the end."""

    proc: subprocess.Popen[bytes]
    session: zenoh.Session
    subs: list[Any] = field(default_factory=list)


@contextmanager
def launched(vehicle: str, scenario: Path, tmp: Path, extra: Sequence[str] = (), *, router_timeout: float,
             grace: float) -> Iterator[Launched]:
    """:func:`launch` on a free port (output in ``tmp/launch.out``, logs in ``tmp``), its router
    waited for up to ``router_timeout`` [s] and a session opened on it; at the end the subscribers
    are undeclared, the session closed and the launcher stopped by its pid (SIGINT, ``grace`` [s])."""
    port = free_port()
    with open(tmp / "launch.out", "wb") as out:
        proc = launch(port, vehicle, scenario, tmp, out, extra)
        run: Launched | None = None
        try:
            wait_listening(port, proc, router_timeout)
            run = Launched(proc, open_session(BusConfig(connect=(f"tcp/127.0.0.1:{port}",))))
            yield run
        finally:
            if run is not None:
                for s in run.subs:
                    s.undeclare()
                run.session.close()
            if proc.poll() is None:
                procs.stop(proc, grace)
