"""``python -m bench`` without an optional yardstick of the planner benchmark (python-tcod, scikit-image;
``.[test]`` has no tcod): a ``skipped`` row saying so, not a failure, and exit 0."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[3]

# the runner's own main(), in a fresh interpreter where importing the blocked packages fails, on small maps
RUNNER = """
import importlib.abc, sys
BLOCKED = set(sys.argv[1].split(","))
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, Block())
from bench import __main__ as runner, bench_planner
bench_planner.SHAPES = ((30, 30), (6, 6, 6))
sys.exit(runner.main(["--only", "planner", "--json", sys.argv[2]]))
"""


def run_without(blocked: str, tmp_path: Path) -> tuple[subprocess.CompletedProcess[str], dict]:
    out = tmp_path / "bench.json"
    r = subprocess.run([sys.executable, "-c", RUNNER, blocked, str(out)], cwd=ROOT, capture_output=True,
                       text=True, timeout=240)
    return r, json.loads(out.read_text()) if out.exists() else {}


@pytest.mark.parametrize(("blocked", "skipped", "kept"), [
    ("tcod,pyastar2d", ["pyastar2d A* (anchor)", "tcod CustomGraph, no corner cutting (anchor)"],
     "ratio plan() / MCP 30x30"),
    ("tcod,pyastar2d,skimage", ["pyastar2d A* (anchor)", "skimage MCP_Geometric (anchor)",
                                "tcod CustomGraph, no corner cutting (anchor)"], None),
])
def test_a_missing_anchor_is_a_skipped_row_not_a_failure(tmp_path, blocked, skipped, kept):
    r, d = run_without(blocked, tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    assert d["failed"] == []
    rows = {row["what"]: row for row in d["rows"]}
    assert sorted(w for w, row in rows.items() if row["measured"] == "skipped") == skipped
    for w in skipped:
        assert "is not installed" in rows[w]["note"] and "pip install -e '.[bench]'" in rows[w]["note"]
        (line,) = [ln for ln in r.stdout.splitlines() if w in ln]  # one line of the table
        assert line.split()[-2:] == ["skipped", "-"]  # measured, and no verdict
    assert rows["plan() 30x30, 20 % obstacles, corner to corner"]["measured"] > 0
    blocked_labels = ("tcod", "pyastar2d") + (("MCP",) if "skimage" in blocked else ())
    assert not any(b in w and "skipped" != row["measured"] for w, row in rows.items() for b in blocked_labels)
    if kept:
        assert rows[kept]["measured"] > 0
    assert "Traceback" not in r.stderr and "FAILED" not in r.stdout


@pytest.mark.parametrize("shape", [(7, 6), (4, 5, 3)])
def test_the_exact_tcod_graph_allows_exactly_the_planners_moves(shape):
    # the tcod row is "the same problem" only if its per-edge cost arrays are the ICD's move rule
    from bench.bench_planner import corner_free
    from services.planner.grid import OFFSETS, move_valid

    occ = np.random.default_rng(3).random(shape) < 0.3
    for o in OFFSETS[len(shape)]:
        move = tuple(int(c) for c in o)
        ok = corner_free(occ, move)
        for q in np.ndindex(*shape):
            p = tuple(a - m for a, m in zip(q, move, strict=True))
            assert ok[q] == move_valid(occ, p, q), (move, q)
