"""deploy.procs: a child stopped by its pid, SIGINT first, SIGKILL after the grace period."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from deploy import procs

pytestmark = pytest.mark.process

IGNORES_SIGINT = ("import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
                  "print('up', flush=True); time.sleep(60)")


def child(code: str) -> subprocess.Popen[bytes]:
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE)
    assert p.stdout is not None and p.stdout.readline() == b"up\n"
    return p


def test_sigint_stops_a_python_child():
    p = child("import time; print('up', flush=True); time.sleep(60)")
    assert procs.stop(p, grace=10.0) == -signal.SIGINT  # an uncaught KeyboardInterrupt


def test_sigkill_after_the_grace_period():
    p = child(IGNORES_SIGINT)
    t0 = time.monotonic()
    assert procs.stop(p, grace=0.5) == -signal.SIGKILL
    assert time.monotonic() - t0 < 5.0


def test_an_exited_child_gives_its_exit_code():
    p = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    p.wait(timeout=30)
    assert procs.stop(p, grace=1.0) == 3


def test_a_spawned_child_writes_its_log_in_its_folder_and_stop_children_stops_every_one(tmp_path):
    first = procs.spawn("first", [sys.executable, "-c", IGNORES_SIGINT], tmp_path / "first.log", cwd=tmp_path,
                        env={})
    second = procs.spawn("second", [sys.executable, "-c", "import os, time; print(os.getcwd(), flush=True); "
                                    "time.sleep(60)"], tmp_path / "second.log", cwd=tmp_path, env={})
    try:
        deadline = time.monotonic() + 20.0
        logs = (tmp_path / "first.log", tmp_path / "second.log")
        while any(procs.last_line(p) == "" for p in logs) and time.monotonic() < deadline:
            # both up (the first ignores SIGINT from then on)
            time.sleep(0.05)
        assert procs.last_line(tmp_path / "second.log") == f": {tmp_path}"
    finally:
        procs.stop_children([first, second], grace=1.0)
    assert second.proc.returncode == -signal.SIGINT and first.proc.returncode == -signal.SIGKILL
    assert first.log.closed and second.log.closed


def test_last_line_is_the_last_line_written_or_nothing(tmp_path):
    log = tmp_path / "x.log"
    assert procs.last_line(log) == ""  # no file
    log.write_text("")
    assert procs.last_line(log) == ""
    log.write_text("starting\nsim: --scenario: no such file  \n\n  \n")
    assert procs.last_line(log) == ": sim: --scenario: no such file"


THREADS = ("import threading, time; threading.Thread(target=time.sleep, args=(60,), daemon=True).start(); "
           "print('up', flush=True); time.sleep(60)")


def test_set_realtime_puts_every_thread_of_a_child_on_sched_fifo():
    import os

    p = child(THREADS)
    try:
        try:
            n = procs.set_realtime(p.pid, 5)
        except PermissionError:
            pytest.skip("needs root or CAP_SYS_NICE")
        tids = [int(t) for t in os.listdir(f"/proc/{p.pid}/task")]
        assert n == len(tids) >= 2
        assert all(os.sched_getscheduler(t) == os.SCHED_FIFO for t in tids)
        assert all(os.sched_getparam(t).sched_priority == 5 for t in tids)
        for bad in (0, 100, 1.5, True):
            with pytest.raises(ValueError, match="priority"):
                procs.set_realtime(p.pid, bad)  # type: ignore[arg-type]
        assert os.sched_getparam(p.pid).sched_priority == 5  # unchanged
    finally:
        procs.stop(p, 2.0)
