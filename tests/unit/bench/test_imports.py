"""Every benchmark module imports (a renamed or removed name in a shared bench module breaks the
benchmarks that use it, and no other test imports all of them)."""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[3] / "bench"
MODULES = sorted(p.stem for p in BENCH.glob("*.py") if p.stem != "__init__")


@pytest.mark.parametrize("name", MODULES)
def test_the_benchmark_module_imports(name: str) -> None:
    assert importlib.import_module(f"bench.{name}") is not None
