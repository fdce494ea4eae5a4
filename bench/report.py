"""The pure parts of ``python -m bench``: result rows, the table, the machine line and /proc parsing.

Standard library only, so the unit test (tests/unit/bench/test_report.py) needs nothing else.
"""

from __future__ import annotations

import math
import os
import platform
import re
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True, slots=True)
class Row:
    """One measured number (or a short text) of one benchmark."""

    bench: str  # which benchmark produced it (the ``--only`` name)
    what: str
    measured: float | str
    unit: str = ""
    target: str = ""  # "" when there is none
    note: str = ""

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def fmt_value(v: float | str, unit: str = "") -> str:
    """A number with a sensible number of digits (3 significant, at least), or a text as is."""
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return "yes" if v else "no"
    if math.isnan(v):
        return "-"
    a = abs(v)
    if a < 0.0005:
        return f"0.000 {unit}".rstrip()
    if float(v).is_integer():
        s = f"{v:.0f}"
    elif a >= 100:
        s = f"{v:.1f}"
    elif a >= 10:
        s = f"{v:.1f}"
    elif a >= 1:
        s = f"{v:.2f}"
    elif a >= 0.01:
        s = f"{v:.3f}"
    else:
        s = f"{v:.2g}"
    return f"{s} {unit}".rstrip() if unit else s


def format_table(header: Sequence[str], body: Iterable[Sequence[str]], markdown: bool = False) -> str:
    """A plain-text table with aligned columns, or a Markdown one (``|`` in cells escaped)."""
    rows = [list(map(str, r)) for r in body]
    head = list(map(str, header))
    if markdown:
        def esc(c: str) -> str:
            return c.replace("|", "\\|")
        lines = ["| " + " | ".join(esc(c) for c in head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(esc(c) for c in r) + " |" for r in rows]
        return "\n".join(lines)
    widths = [max(len(r[i]) if i < len(r) else 0 for r in [head, *rows]) for i in range(len(head))]
    def line(cells: Sequence[str]) -> str:
        return "  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=False)).rstrip()
    return "\n".join([line(head), line(["-" * w for w in widths]), *(line(r) for r in rows)])


_TARGET = re.compile(r"^\s*(<=|>=|<|>|≤|≥)?\s*([0-9]*\.?[0-9]+)\s*(x|%)?")
_NUMBER = r"[-+]?[0-9]*\.?[0-9]+"


def verdict(row: Row) -> str:
    """``met`` / ``missed`` for a row whose target reads ``<= N``, ``>= N``, ``<= Nx ...`` or ``>= N % ...``
    (a bare ``N`` is an upper bound)
    and whose measurement has such a number (the value itself, or in a text the first number followed
    by the target's ``x`` / ``%``; a sign is dropped for ``%``: "+1.3 %" is 1.3); ``""`` when the row
    has no such target or the text none such a number."""
    m = _TARGET.match(row.target)
    if m is None:
        return ""
    op, bound, suffix = m.group(1) or "<=", float(m.group(2)), m.group(3)
    if isinstance(row.measured, (int, float)) and not isinstance(row.measured, bool):
        if suffix or math.isnan(float(row.measured)):
            return ""
        value = float(row.measured)
    else:
        text = str(row.measured)
        found = re.search(f"({_NUMBER})\\s*{re.escape(suffix)}" if suffix else f"^\\s*({_NUMBER})", text)
        if found is None:
            return ""
        value = abs(float(found.group(1))) if suffix == "%" else float(found.group(1))
    ok = {"<=": value <= bound, "≤": value <= bound, "<": value < bound,
          ">=": value >= bound, "≥": value >= bound, ">": value > bound}[op]
    return "met" if ok else "missed"


def rows_table(rows: Sequence[Row], markdown: bool = False) -> str:
    """The one table of ``python -m bench``: benchmark, what, target, measured, met / missed."""
    body = [(r.bench, r.what + (f" ({r.note})" if r.note else ""), r.target or "-",
             fmt_value(r.measured, r.unit), verdict(r) or "-") for r in rows]
    return format_table(("bench", "what", "target", "measured", "met?"), body, markdown)


README_BEGIN = "<!-- python -m bench: begin -->"
README_END = "<!-- python -m bench: end -->"


def replace_block(text: str, block: str) -> str:
    """``text`` with what lies between :data:`README_BEGIN` and :data:`README_END` replaced by ``block``;
    ValueError if the markers are not there once each, in that order."""
    i, j = text.find(README_BEGIN), text.find(README_END)
    if i < 0 or j < i or text.count(README_BEGIN) != 1 or text.count(README_END) != 1:
        raise ValueError(f"the markers {README_BEGIN!r} and {README_END!r} must appear once each, in order")
    return text[: i + len(README_BEGIN)] + "\n" + block.strip("\n") + "\n" + text[j:]


# ------------------------------------------------------------------ the machine
def cpu_model(cpuinfo: str) -> tuple[str, int]:
    """CPU model name and the number of logical CPUs, from the text of /proc/cpuinfo."""
    model, n = "", 0
    for ln in cpuinfo.splitlines():
        key, _, value = ln.partition(":")
        key = key.strip()
        if key == "processor":
            n += 1
        elif key in ("model name", "Model", "cpu model") and not model:
            model = value.strip()
    return model or "unknown CPU", n


def mem_total_kib(meminfo: str) -> int:
    """MemTotal [KiB] from the text of /proc/meminfo (0 when absent)."""
    for ln in meminfo.splitlines():
        if ln.startswith("MemTotal:"):
            return int(ln.split()[1])
    return 0


def _read(path: str) -> str:
    try:
        return Path(path).read_text()
    except OSError:
        return ""


def machine(versions: dict[str, str]) -> dict[str, str]:
    """What the numbers were measured on: CPU, RAM, OS, Python and ``versions`` (library -> version)."""
    model, n = cpu_model(_read("/proc/cpuinfo"))
    ram = mem_total_kib(_read("/proc/meminfo"))
    return {"cpu": f"{model} x {n or os.cpu_count()}", "ram": f"{ram / 2**20:.1f} GiB" if ram else "unknown",
            "os": f"{platform.system()} {platform.release()}", "python": platform.python_version(),
            **versions, "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}


def machine_line(m: dict[str, str]) -> str:
    return ", ".join(f"{k} {v}" for k, v in m.items())


# ------------------------------------------------------------------ /proc sampling
def parse_stat_cpu_ticks(stat: str) -> int:
    """utime + stime [clock ticks] from the text of /proc/<pid>/stat (the command may hold spaces
    and parentheses: the fields are counted after the last ')')."""
    rest = stat[stat.rindex(")") + 2:].split()
    # rest[0] is field 3 (state); utime and stime are fields 14 and 15
    return int(rest[11]) + int(rest[12])


def parse_status_rss_kib(status: str) -> int:
    """VmRSS [KiB] from the text of /proc/<pid>/status (0 for a process without one)."""
    for ln in status.splitlines():
        if ln.startswith("VmRSS:"):
            return int(ln.split()[1])
    return 0


@dataclass
class ProcUsage:
    """CPU time and resident memory of one process over a sampled stretch."""

    name: str
    pid: int
    ticks0: int | None = None
    ticks1: int | None = None
    t0: float = 0.0
    t1: float = 0.0
    peak_rss_kib: int = 0
    samples: int = 0

    def add(self, t: float, ticks: int, rss_kib: int) -> None:
        if self.ticks0 is None:
            self.ticks0, self.t0 = ticks, t
        self.ticks1, self.t1 = ticks, t
        self.peak_rss_kib = max(self.peak_rss_kib, rss_kib)
        self.samples += 1

    def cpu_percent(self, hz: float) -> float:
        """Mean CPU use between the first and the last sample [% of one core]."""
        if self.ticks0 is None or self.ticks1 is None or self.t1 <= self.t0:
            return math.nan
        return 100.0 * (self.ticks1 - self.ticks0) / hz / (self.t1 - self.t0)


@dataclass
class ProcSampler:
    """Samples /proc/<pid>/stat and /proc/<pid>/status of named processes in a thread, every ``period`` s."""

    pids: dict[str, int]
    period: float = 0.25
    read: Callable[[str], str] = _read
    usage: dict[str, ProcUsage] = field(default_factory=dict)
    _stop: threading.Event = field(default_factory=threading.Event)
    _thread: threading.Thread | None = None

    def __post_init__(self) -> None:
        self.usage = {n: ProcUsage(n, p) for n, p in self.pids.items()}

    def sample(self, t: float | None = None) -> None:
        t = time.monotonic() if t is None else t
        for u in self.usage.values():
            stat, status = self.read(f"/proc/{u.pid}/stat"), self.read(f"/proc/{u.pid}/status")
            if stat and status:
                u.add(t, parse_stat_cpu_ticks(stat), parse_status_rss_kib(status))

    def _run(self) -> None:
        while not self._stop.is_set():
            self.sample()
            self._stop.wait(self.period)

    def __enter__(self) -> ProcSampler:
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self.sample()


def clock_ticks() -> float:
    return float(os.sysconf("SC_CLK_TCK")) if hasattr(os, "sysconf") else 100.0


def repeats_main(run: Callable[[int, bool], Sequence[Row]], doc: str | None,
                 argv: list[str] | None = None) -> int:
    """The command line of a benchmark whose ``run(repeats, quick)`` returns rows: ``--repeats N``
    (default 5), ``--quick``; prints the rows' table."""
    import argparse

    ap = argparse.ArgumentParser(description=(doc or "").splitlines()[0] if doc else None)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    print(rows_table(run(args.repeats, args.quick)))
    return 0
