"""Child processes of the tools: started with their log file, stopped by their pid (a signal, a
grace period, then SIGKILL). The launcher's use of them: docs/operating.md, "The launcher"."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

KILL_WAIT_S = 10.0  # [s] for the exit after SIGKILL


def interrupt(proc: subprocess.Popen[Any], sig: int = signal.SIGINT) -> None:
    """Send ``sig`` to ``proc`` (by its pid) if it is still running."""
    if proc.poll() is None:
        proc.send_signal(sig)


def reap(proc: subprocess.Popen[Any], grace: float) -> int | None:
    """Wait up to ``grace`` [s] for ``proc`` to exit, then SIGKILL it; returns its exit code."""
    try:
        proc.wait(timeout=max(0.0, grace))
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=KILL_WAIT_S)
    return proc.returncode


def stop(proc: subprocess.Popen[Any], grace: float, sig: int = signal.SIGINT) -> int | None:
    """``sig`` (SIGINT: the services shut down cleanly on it), up to ``grace`` [s], then SIGKILL;
    returns the exit code."""
    interrupt(proc, sig)
    return reap(proc, grace)


@dataclass(slots=True)
class Child:
    """A named child process and the log file its output goes to."""

    name: str
    proc: subprocess.Popen[bytes]
    log: IO[bytes]


def spawn(name: str, cmd: Sequence[str], log_path: Path, *, cwd: Path, env: Mapping[str, str]) -> Child:
    """Start ``cmd`` in ``cwd`` with ``env``, its stdout and stderr into ``log_path``."""
    log = open(log_path, "wb")
    proc = subprocess.Popen(list(cmd), stdout=log, stderr=subprocess.STDOUT, cwd=cwd, env=env)
    return Child(name, proc, log)


def set_realtime(pid: int, priority: int) -> int:
    """Every thread of process ``pid`` to the real-time policy SCHED_FIFO at ``priority`` (1-99; the
    threads it starts later inherit it); returns how many threads were set. Raises PermissionError
    without root or CAP_SYS_NICE, ValueError for a priority out of range."""
    lo, hi = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    if isinstance(priority, bool) or not isinstance(priority, int) or not lo <= priority <= hi:
        raise ValueError(f"real-time priority must be an integer in {lo}..{hi}, got {priority!r}")
    try:
        tids = sorted(int(t) for t in os.listdir(f"/proc/{pid}/task"))
    except FileNotFoundError:
        tids = [pid]
    done = 0
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            done += 1
        except ProcessLookupError:
            continue  # a thread that ended meanwhile
    return done


def stop_children(children: Sequence[Child], grace: float = 5.0) -> None:
    """SIGINT every child, last started first (the services shut down cleanly on it), then SIGKILL
    those still running after ``grace`` [s] in all; closes their logs."""
    for c in reversed(children):
        interrupt(c.proc)
    deadline = time.monotonic() + grace
    for c in reversed(children):
        reap(c.proc, max(0.1, deadline - time.monotonic()))
        c.log.close()


def last_line(log: Path) -> str:
    """``": LINE"``, the last line a child wrote (its one-line reason for a usage or configuration
    error), or ``""``."""
    try:
        lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return ""
    return f": {lines[-1].strip()}" if lines else ""
