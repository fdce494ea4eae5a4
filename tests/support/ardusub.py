"""Start and stop the real ArduSub SITL binary for tests.

The binary is ``$ARDUSUB_SITL`` (CI sets it; tests skip without it, see :func:`sitl_binary`);
``sub.parm`` beside it, when present, is ArduPilot's SITL submarine defaults file. Each
instance runs in its own directory (it writes ``eeprom.bin`` and ``logs/`` there) with a free
instance number ``N`` (TCP ports ``5760 + 10 N`` .. ``5763 + 10 N`` free on 127.0.0.1) and sends
MAVLink 2 on SERIAL0 to ``udpclient:127.0.0.1:<serial0_udp_port>``::

    sitl = start_ardusub(tmp_path, serial0_udp_port=port, params={"SIM_WIND_SPD": 0.5})
    try:
        ...  # listen with udpin:127.0.0.1:<port>
    finally:
        sitl.stop()

:meth:`ArduSubSITL.stop` stops the process by its pid (SIGTERM, then SIGKILL).
"""

from __future__ import annotations

import os
import random
import signal
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

ENV = "ARDUSUB_SITL"
HOME = "47.0,8.0,0,0"  # lat, lon, alt, heading: the project's default [sim] origin
MODEL = "vectored"  # BlueROV2-like frame (libraries/SITL/SIM_Submarine.cpp)
MAX_INSTANCE = 90  # -I N uses TCP 5760 + 10 N ..; stay below 6700


def sitl_binary() -> Path | None:
    """The ArduSub SITL binary from ``$ARDUSUB_SITL``, or None when it is not set or not executable."""
    value = os.environ.get(ENV)
    if not value:
        return None
    p = Path(value)
    return p if p.is_file() and os.access(p, os.X_OK) else None


def skip_reason() -> str:
    return (f"${ENV} is not set to an ArduSub SITL binary (CI sets it; build one with "
            "./waf configure --board sitl && ./waf sub)")


def _tcp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def instance_free(n: int) -> bool:
    """True when ArduSub instance ``n``'s TCP ports (5760..5763 + 10 n) are all free."""
    return all(_tcp_free(5760 + 10 * n + k) for k in range(4))


@dataclass
class ArduSubSITL:
    """A running ArduSub SITL process."""

    proc: subprocess.Popen[bytes]
    instance: int
    workdir: Path
    log_path: Path

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def stop(self, grace: float = 5.0) -> int | None:
        """Stop the process by pid (SIGTERM, SIGKILL after ``grace`` [s]); its exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=grace)
        return self.proc.returncode


def start_ardusub(tmp_path: Path, *, serial0_udp_port: int, params: dict[str, float],
                  instance: int | None = None) -> ArduSubSITL:
    """Start ArduSub SITL (``--model vectored --speedup 1 --home 47.0,8.0,0,0``) in a fresh
    directory under ``tmp_path``, sending MAVLink 2 to ``udpclient:127.0.0.1:<serial0_udp_port>``.

    ``params`` are written to an extra defaults file after ``sub.parm``; ``instance`` is the
    ``-I`` number (default: a free one, probed). Raises RuntimeError when ``$ARDUSUB_SITL`` is
    not set or SITL exits at once (if another process took the probed ports first, another
    instance is tried).
    """
    exe = sitl_binary()
    if exe is None:
        raise RuntimeError(skip_reason())
    defaults = [exe.parent / "sub.parm"] if (exe.parent / "sub.parm").is_file() else []
    tries = 1 if instance is not None else 5
    last_log = ""
    for attempt in range(tries):
        n = instance if instance is not None else _pick_instance()
        workdir = Path(tmp_path) / f"ardusub-I{n}-{attempt}"
        workdir.mkdir(parents=True, exist_ok=True)
        files = list(defaults)
        if params:
            extra = workdir / "extra.parm"
            extra.write_text("".join(f"{k} {float(v):g}\n" for k, v in params.items()))
            files.append(extra)
        cmd = [str(exe), "--model", MODEL, "--speedup", "1", "-I", str(n), "--home", HOME,
               "--serial0", f"udpclient:127.0.0.1:{int(serial0_udp_port)}"]
        if files:
            cmd += ["--defaults", ",".join(str(f) for f in files)]
        log_path = workdir / "ardusub.log"
        with open(log_path, "wb") as log:
            proc = subprocess.Popen(cmd, cwd=workdir, stdout=log, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL)
        sitl = ArduSubSITL(proc, n, workdir, log_path)
        # a clash on its ports makes it exit within a moment; otherwise it keeps running
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline and sitl.alive():
            time.sleep(0.05)
        if sitl.alive():
            return sitl
        last_log = sitl.log_text()[-2000:]
        sitl.stop()
    raise RuntimeError(f"ArduSub SITL did not start; its last output:\n{last_log}")


def _pick_instance() -> int:
    candidates = list(range(1, MAX_INSTANCE))
    random.shuffle(candidates)  # test runs side by side rarely pick the same
    for n in candidates:
        if instance_free(n):
            return n
    raise RuntimeError("no free ArduSub SITL instance number (TCP 5770..6663 all busy)")
