"""Test-suite wide rules."""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """A test that runs the whole stack starts processes: every ``sitl`` test is also ``process``."""
    for item in items:
        if item.get_closest_marker("sitl") is not None and item.get_closest_marker("process") is None:
            item.add_marker(pytest.mark.process)
