"""One ArduSub SITL process: started in its own folder with ``--wipe`` on a free instance, ready once
its TCP ports listen, stopped by its pid. :func:`start` is the whole of it for the tests and the
benchmarks (a temporary folder, ``sub.parm`` plus a defaults file of ``params``); the launcher and the
test harness start the command of a prepared :class:`sitl.setup.Setup` with :class:`SitlProcess`.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO

from sitl import ArdusubError
from sitl.frame import DEFAULT_HOME
from sitl.setup import SerialPorts, resolve_binary, sitl_command, tcp_ports, vehicle_defaults, write_defaults

#: instance numbers tried (-I N uses TCP 5760+10N ..; stay below 6700)
INSTANCES = range(1, 90)
#: a clash on its ports makes the SITL exit within this long [s]; alive after it = started
SETTLE_S = 1.0


def _bound(port: int) -> bool:
    """True when something holds TCP ``port`` on 127.0.0.1 (probed by bind: no client is taken)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return True
    return False


def _tcp_free(port: int) -> bool:
    """Nothing holds TCP ``port`` on 127.0.0.1 and nothing answers there."""
    if _bound(port):
        return False
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) != 0


def free_instance(candidates: Sequence[int] | None = None) -> int:
    """An instance number whose TCP ports 5760+10N..5763+10N are free on 127.0.0.1 now.
    Starts from a pid-dependent place so that concurrent users rarely probe the same N."""
    cands = list(candidates) if candidates is not None else list(INSTANCES)
    k = os.getpid() % len(cands)
    for n in cands[k:] + cands[:k]:
        if all(_tcp_free(p) for p in tcp_ports(n)):
            return n
    raise ArdusubError("no ArduSub SITL instance with free TCP ports 5760+10N..5763+10N")


class SitlProcess(SerialPorts):
    """One ArduSub SITL process of command ``cmd`` (from :func:`sitl.setup.sitl_command`), run in
    ``work_dir`` with its output in ``log_path``; a context manager (start, then stop and clean up).
    ``remove_dir``: the folder is removed when it is closed."""

    def __init__(self, cmd: Sequence[str], *, work_dir: Path, instance: int, log_path: Path | None = None,
                 remove_dir: bool = False, serial0_udp_port: int | None = None) -> None:
        self.cmd = list(cmd)
        self.work_dir = Path(work_dir)
        self.instance = instance
        self.log_path = log_path if log_path is not None else self.work_dir / "ardusub.log"
        self.remove_dir = remove_dir
        self.serial0_udp_port = serial0_udp_port  # where SERIAL0 sends (udpclient), when known
        self.proc: subprocess.Popen[bytes] | None = None
        self.log: IO[bytes] | None = None

    # ------------------------------------------------------------- ports
    @property
    def sim_state_url(self) -> str:
        return f"tcp:127.0.0.1:{self.serial1}"

    # ------------------------------------------------------------- process
    @property
    def pid(self) -> int:
        assert self.proc is not None, "not started"
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def start(self, ready_timeout: float = 10.0) -> SitlProcess:
        """Start it and wait until SERIAL1 and SERIAL2 listen; ArdusubError (with its last output)
        when it exits first or they do not within ``ready_timeout`` [s]."""
        if self.proc is not None:
            return self
        self.work_dir.mkdir(parents=True, exist_ok=True)
        self.log = open(self.log_path, "ab")
        self.proc = subprocess.Popen(self.cmd, cwd=self.work_dir, stdout=self.log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL)
        t0 = time.monotonic()
        while True:
            if not self.alive():
                break
            waited = time.monotonic() - t0
            if waited >= SETTLE_S and _bound(self.serial1) and _bound(self.serial2):
                return self
            if waited > max(ready_timeout, SETTLE_S):
                break
            time.sleep(0.05)
        out = self.log_text()[-2000:]
        self.stop()
        raise ArdusubError(f"ArduSub SITL (instance {self.instance}) did not start; its last output:\n{out}")

    def stop(self, grace: float = 5.0) -> int | None:
        """Stop the process by its pid (SIGTERM, SIGKILL after ``grace`` [s]); its exit code."""
        p = self.proc
        if p is not None and p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=grace)
        if self.log is not None:
            self.log.close()
        return None if p is None else p.returncode

    def close(self) -> None:
        """Stop it and, with ``remove_dir``, remove its folder."""
        self.stop()
        if self.remove_dir:
            shutil.rmtree(self.work_dir, ignore_errors=True)

    def __enter__(self) -> SitlProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()


def free_udp_port() -> int:
    """A UDP port that was free on 127.0.0.1 a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start(binary: Path | str | None = None, *, serial0_udp_port: int | None = None,
          params: Mapping[str, float] | None = None, instance: int | None = None,
          home: tuple[float, float] = DEFAULT_HOME, speedup: float = 1.0, parent: Path | None = None,
          tries: int = 5) -> SitlProcess:
    """A started ArduSub SITL (``binary``, default ``$ARDUSUB_SITL``) in a fresh folder under ``parent``
    (default: a temporary folder, removed when it is closed), with ArduPilot's ``sub.parm`` and then
    ``params`` as defaults files, SERIAL0 sending MAVLink 2 to ``udpclient:127.0.0.1:<serial0_udp_port>``
    (None: a free port, :attr:`SitlProcess.serial0_udp_port`).
    ``instance`` None: a free one, another if the SITL exits at once (someone took its ports first).
    """
    exe = resolve_binary(binary)
    port = free_udp_port() if serial0_udp_port is None else serial0_udp_port
    sub_parm = vehicle_defaults(exe)
    last: ArdusubError | None = None
    for _ in range(1 if instance is not None else tries):
        n = instance if instance is not None else free_instance()
        work_dir = Path(tempfile.mkdtemp(prefix=f"ardusub-I{n}-", dir=parent))
        defaults = [*([sub_parm] if sub_parm else []), write_defaults(work_dir / "extra.parm", params or {})]
        sp = SitlProcess(sitl_command(exe, instance=n, home=home, defaults=defaults,
                                      serial0_udp_port=port, speedup=speedup),
                         work_dir=work_dir, instance=n, remove_dir=parent is None, serial0_udp_port=port)
        try:
            return sp.start()
        except ArdusubError as exc:
            last = exc
            if parent is None:
                shutil.rmtree(work_dir, ignore_errors=True)
    assert last is not None
    raise last
