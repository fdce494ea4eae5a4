"""Start and stop one ArduSub SITL instance (the binary named by ``$ARDUSUB_SITL``, with the ``sub.parm``
beside it) for the bench scripts.

Each instance runs in a fresh temporary directory (it writes ``eeprom.bin`` and ``logs/`` there)
with ``--model vectored --speedup 1 --home 47.0,8.0,0,0``, ArduPilot's ``sub.parm`` and an extra
defaults file written from ``params``; SERIAL0 sends MAVLink 2 to ``udpclient:127.0.0.1:PORT``.
Instance ``N`` uses TCP ports 5760+10N .. 5763+10N; :func:`free_instance` picks one whose ports are
free (other people run instances on the same machine). The process is stopped by its pid.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

#: the folder of the ArduSub SITL binary ($ARDUSUB_SITL) and its sub.parm
ARDUSUB = Path(os.environ.get("ARDUSUB_SITL", "ardusub")).resolve().parent


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_instance(first: int = 6, last: int = 40) -> int:
    """The first instance number in [first, last] whose TCP ports 5760+10N..5763+10N are free."""
    for n in range(first, last + 1):
        if all(_port_free(5760 + 10 * n + k) for k in range(4)):
            return n
    raise RuntimeError("no free ArduSub SITL instance")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Sitl:
    """One ArduSub SITL process; use as a context manager."""

    def __init__(self, udp_port: int, params: dict[str, float] | None = None,
                 instance: int | None = None) -> None:
        self.udp_port = udp_port
        self.params = dict(params or {})
        self.instance = free_instance() if instance is None else instance
        self.dir = Path(tempfile.mkdtemp(prefix="ardusub-"))
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def sim_state_url(self) -> str:
        """SERIAL1 (TCP 5762 + 10 N), where SIM_STATE can be requested."""
        return f"tcp:127.0.0.1:{5762 + 10 * self.instance}"

    def start(self) -> Sitl:
        extra = self.dir / "extra.parm"
        extra.write_text("".join(f"{k} {v}\n" for k, v in self.params.items()))
        cmd = [str(ARDUSUB / "ardusub"), "--model", "vectored", "--speedup", "1",
               f"-I{self.instance}", "--home", "47.0,8.0,0,0",
               "--defaults", f"{ARDUSUB / 'sub.parm'},{extra}",
               "--serial0", f"udpclient:127.0.0.1:{self.udp_port}"]
        log = open(self.dir / "sitl.log", "wb")
        self.proc = subprocess.Popen(cmd, cwd=self.dir, stdout=log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        log.close()
        time.sleep(1.0)
        if self.proc.poll() is not None:
            raise RuntimeError(f"ardusub exited at once: {(self.dir / 'sitl.log').read_text()[-2000:]}")
        return self

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)

    def __enter__(self) -> Sitl:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
