"""A service still waiting for its router stops at once on SIGINT or SIGTERM."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading

import pytest

from tests.support.harness import ROOT, free_port, wait_for

pytestmark = pytest.mark.process


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("service", ["services.estimator", "services.planner"])
def test_service_waiting_for_the_router_stops_on_a_signal(service, sig):
    endpoint = f"tcp/127.0.0.1:{free_port()}"  # nothing listens there
    proc = subprocess.Popen([sys.executable, "-m", service, "--connect", endpoint], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []

    def read() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append(line)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        wait_for(lambda: any("connecting to" in ln for ln in lines), 60, "the service to reach zenoh.open")
        assert proc.poll() is None  # it waits for the router
        proc.send_signal(sig)
        rc = proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        reader.join(timeout=5)
    assert rc == -sig
