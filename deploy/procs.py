"""Stopping child processes: a signal to the pid, a grace period, then SIGKILL."""

from __future__ import annotations

import signal
import subprocess
from typing import Any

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
