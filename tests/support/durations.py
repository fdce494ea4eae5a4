"""The suite's per-file duration table (tests/durations.json): the seconds each test file took in a
measured run, read by tests/conftest.py to hand the longest files to the pytest-xdist workers first
(docs/testing.md, "How long it takes"). Rewritten from a run's JUnit XML with

    python -m tests.support.durations RUN.xml [--out tests/durations.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path

TABLE = Path(__file__).resolve().parents[1] / "durations.json"
#: [s] a file the table does not know (new since it was measured): among the longer ones, so that a
#: new slow file does not end the run alone
UNKNOWN_S = 20.0


def file_of(classname: str, name: str) -> str:
    """The test file of a JUnit testcase (``tests.sitl.test_fleet`` -> ``tests/sitl/test_fleet.py``;
    a class's tests: ``tests.x.test_y.TestZ`` -> ``tests/x/test_y.py``)."""
    parts = classname.split(".")
    while parts and not parts[-1].startswith("test_"):
        parts.pop()
    if not parts:
        raise ValueError(f"no test module in {classname!r} ({name})")
    return "/".join(parts) + ".py"


def from_junit(xml_text: str) -> dict[str, float]:
    """Seconds per test file (every phase of every test case) in a JUnit XML report."""
    totals: dict[str, float] = defaultdict(float)
    for case in ET.fromstring(xml_text).iter("testcase"):
        totals[file_of(case.get("classname", ""), case.get("name", ""))] += float(case.get("time") or 0.0)
    return {k: round(v, 1) for k, v in sorted(totals.items(), key=lambda kv: (-kv[1], kv[0]))}


def load(path: Path = TABLE) -> dict[str, float]:
    """The table; empty when there is none or it does not read (the order is then collection order)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    if not isinstance(data, dict):
        return {}
    return {str(k): float(v) for k, v in data.items() if isinstance(v, (int, float))}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.support.durations",
                                description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("junit", type=Path, help="a run's report (pytest --junitxml=RUN.xml)")
    p.add_argument("--out", type=Path, default=TABLE, help=f"the table to write (default {TABLE.name})")
    ns = p.parse_args(argv)
    try:
        table = from_junit(ns.junit.read_text())
    except (OSError, ET.ParseError, ValueError) as exc:
        print(f"durations: {ns.junit}: {exc}", file=sys.stderr)
        return 2
    ns.out.write_text(json.dumps(table, indent=0) + "\n")
    print(f"durations: {len(table)} files, {sum(table.values()):.0f} s in all -> {ns.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
