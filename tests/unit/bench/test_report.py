"""The pure parts of ``python -m bench`` (bench/report.py): table formatting and /proc parsing."""

from __future__ import annotations

import math

import pytest

from bench.report import (
    README_BEGIN,
    README_END,
    ProcSampler,
    Row,
    cpu_model,
    fmt_value,
    format_table,
    mem_total_kib,
    parse_stat_cpu_ticks,
    parse_status_rss_kib,
    replace_block,
    rows_table,
    verdict,
)

# /proc/<pid>/stat of a process whose command holds a space and a ')': utime 1234, stime 56
STAT = ("4242 (python -m sim) x) S 4200 4242 4200 0 -1 4194560 12000 0 0 0 1234 56 0 0 20 0 9 0 "
        "777 1300000000 18000 18446744073709551615 1 1 0 0 0 0 0 16781312 2 0 0 0 17 1 0 0 0 0 0")

STATUS = """Name:\tpython
Umask:\t0022
State:\tS (sleeping)
VmPeak:\t 1402340 kB
VmRSS:\t   73284 kB
RssAnon:\t   51000 kB
Threads:\t9
"""

CPUINFO = """processor\t: 0
vendor_id\t: GenuineIntel
model name\t: Intel(R) Xeon(R) CPU @ 2.20GHz
cpu MHz\t\t: 2200.000

processor\t: 1
vendor_id\t: GenuineIntel
model name\t: Intel(R) Xeon(R) CPU @ 2.20GHz
"""

MEMINFO = "MemTotal:        8152676 kB\nMemFree:          512000 kB\n"


def test_stat_ticks_are_utime_plus_stime_after_the_last_parenthesis():
    assert parse_stat_cpu_ticks(STAT) == 1234 + 56


def test_status_rss_and_a_kernel_thread_without_one():
    assert parse_status_rss_kib(STATUS) == 73284
    assert parse_status_rss_kib("Name:\tkthreadd\nState:\tS (sleeping)\n") == 0


def test_cpuinfo_and_meminfo():
    assert cpu_model(CPUINFO) == ("Intel(R) Xeon(R) CPU @ 2.20GHz", 2)
    assert cpu_model("") == ("unknown CPU", 0)
    assert mem_total_kib(MEMINFO) == 8152676
    assert mem_total_kib("") == 0


def test_sampler_mean_cpu_and_peak_rss_from_fake_proc_files():
    # 100 ticks/s: 50 ticks of CPU over 2 s of wall time = 25 % of a core; RSS peaks in the middle
    files = {"/proc/7/stat": [STAT.replace(" 1234 56 ", f" {u} 0 ") for u in (1000, 1030, 1050)],
             "/proc/7/status": [STATUS.replace("73284", r) for r in ("1000", "4096", "2048")]}
    i = [0]

    def read(path: str) -> str:
        return files[path][i[0]] if path in files else ""

    s = ProcSampler({"sim": 7, "gone": 8}, read=read)
    for k, t in enumerate((10.0, 11.0, 12.0)):
        i[0] = k
        s.sample(t)
    u = s.usage["sim"]
    assert u.samples == 3 and u.peak_rss_kib == 4096
    assert u.cpu_percent(100.0) == pytest.approx(25.0)
    assert s.usage["gone"].samples == 0 and math.isnan(s.usage["gone"].cpu_percent(100.0))


def test_values_keep_three_significant_digits():
    assert fmt_value(0.0563, "s") == "0.056 s"
    assert fmt_value(20.0, "Hz") == "20 Hz"
    assert fmt_value(1595.222, "cells") == "1595.2 cells"
    assert fmt_value(4.2) == "4.20"
    assert fmt_value(0.00123, "ms") == "0.0012 ms"
    assert fmt_value(3e-13, "m/s") == "0.000 m/s"
    assert fmt_value(math.nan, "m") == "-"
    assert fmt_value("0.52 s / 1.18 s") == "0.52 s / 1.18 s"


def test_plain_table_aligns_columns_and_markdown_escapes_bars():
    text = format_table(("a", "bb"), [("xxx", "1"), ("y", "22222")])
    lines = text.splitlines()
    assert lines[0] == "a    bb"
    assert lines[1] == "---  -----"
    assert lines[2] == "xxx  1"
    assert lines[3] == "y    22222"
    md = format_table(("what", "v"), [("|est - true|", "3")], markdown=True)
    assert md.splitlines() == ["| what | v |", "|---|---|", "| \\|est - true\\| | 3 |"]


def test_rows_table_has_target_dash_and_note():
    rows = [Row("loop", "setpoint rate", 20.0, "Hz", ">= 20"),
            Row("zenoh", "round trip", 0.084, "ms", note="median of 2000")]
    md = rows_table(rows, markdown=True).splitlines()
    assert md[0] == "| bench | what | target | measured | met? |"
    assert md[2] == "| loop | setpoint rate | >= 20 | 20 Hz | met |"
    assert md[3] == "| zenoh | round trip (median of 2000) | - | 0.084 ms | - |"
    assert rows[0].as_dict() == {"bench": "loop", "what": "setpoint rate", "measured": 20.0, "unit": "Hz",
                                 "target": ">= 20", "note": ""}


@pytest.mark.parametrize("measured, target, want", [
    (0.05, "<= 0.1", "met"), (0.15, "<= 0.1", "missed"), (0.19, "0.15", "missed"), (19.9, ">= 20", "missed"),
    ("0.209 s (1.12x)", "<= 2x distance", "met"), ("2.98 s (15.87x)", "<= 2x distance", "missed"),
    ("101.3 s (+1.3 %)", "<= 2 % above analytic", "met"), ("98 s (22 % faster)", ">= 15 % faster", "met"),
    ("98 s (12 % faster)", ">= 15 % faster", "missed"), ("skipped", "<= 0.1", ""), (0.5, "", ""),
    (0.5, "same problem", ""), (float("nan"), "<= 1", ""), (3.0, "<= 2x", ""),
])
def test_verdict_reads_the_target_and_the_measurement(measured, target, want):
    assert verdict(Row("b", "w", measured, target=target)) == want


def test_replace_block_keeps_everything_outside_the_markers():
    text = f"head\n{README_BEGIN}\nold table\n{README_END}\ntail\n"
    assert replace_block(text, "new") == f"head\n{README_BEGIN}\nnew\n{README_END}\ntail\n"
    for bad in ("no markers", f"{README_END}\n{README_BEGIN}", f"{README_BEGIN}{README_BEGIN}{README_END}"):
        with pytest.raises(ValueError, match="markers"):
            replace_block(bad, "new")
