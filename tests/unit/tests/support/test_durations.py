"""tests/support/durations.py: the duration table from a JUnit report, and the order it gives."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.support import durations

REPORT = """<?xml version="1.0" encoding="utf-8"?><testsuites><testsuite name="pytest">
<testcase classname="tests.sitl.test_fleet" name="test_a" time="30.5"/>
<testcase classname="tests.sitl.test_fleet" name="test_b[x-1]" time="2.0"/>
<testcase classname="tests.unit.sim.test_world.TestWorld" name="test_c" time="0.3"/>
<testcase classname="tests.test_lint" name="test_ruff" time="4"/>
<testcase classname="tests.unit.sim.test_world" name="test_d"/>
</testsuite></testsuites>"""


def test_the_table_sums_each_file_longest_first() -> None:
    table = durations.from_junit(REPORT)
    assert table == {"tests/sitl/test_fleet.py": 32.5, "tests/test_lint.py": 4.0,
                     "tests/unit/sim/test_world.py": 0.3}
    assert list(table) == ["tests/sitl/test_fleet.py", "tests/test_lint.py", "tests/unit/sim/test_world.py"]


def test_a_classname_without_a_test_module_is_refused() -> None:
    with pytest.raises(ValueError, match="no test module"):
        durations.file_of("conftest", "x")


def test_main_writes_the_table_and_refuses_a_bad_report(tmp_path: Path, capsys) -> None:
    (tmp_path / "run.xml").write_text(REPORT)
    out = tmp_path / "d.json"
    assert durations.main([str(tmp_path / "run.xml"), "--out", str(out)]) == 0
    assert durations.load(out)["tests/sitl/test_fleet.py"] == 32.5
    (tmp_path / "bad.xml").write_text("<testsuites>")
    assert durations.main([str(tmp_path / "bad.xml"), "--out", str(out)]) == 2
    assert "bad.xml" in capsys.readouterr().err
    assert json.loads(out.read_text())["tests/test_lint.py"] == 4.0  # left as it was


def test_a_missing_or_broken_table_loads_empty(tmp_path: Path) -> None:
    assert durations.load(tmp_path / "none.json") == {}
    (tmp_path / "t.json").write_text("[1, 2]")
    assert durations.load(tmp_path / "t.json") == {}


def test_the_shipped_table_knows_the_long_files() -> None:
    table = durations.load()
    assert table, "tests/durations.json is missing"
    assert all(v >= 0.0 for v in table.values())
    root = Path(__file__).resolve().parents[4]
    gone = [f for f in table if not (root / f).is_file()]
    assert not gone, f"tests/durations.json names files that are not there: {gone}"
