"""Test-suite wide rules, and the order the test files are handed out in: the longest first
(tests/durations.json, docs/testing.md "How long it takes")."""

from __future__ import annotations

import pytest

from tests.support import durations


def pytest_configure(config: pytest.Config) -> None:
    """pytest-xdist's own reordering of ``--dist loadfile`` (files with the most tests first) is off:
    the files go out in the order below."""
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """A test that runs the whole stack starts processes: every ``sitl`` test is also ``process``.
    The files are ordered by their measured duration, longest first, each file's tests in their own
    order: pytest-xdist (``--dist loadfile``) gives out whole files in this order, so the long ones
    start at once and the short ones fill in at the end, where they let the workers end together."""
    for item in items:
        if item.get_closest_marker("sitl") is not None and item.get_closest_marker("process") is None:
            item.add_marker(pytest.mark.process)
    table = durations.load()
    if not table:
        return
    root = config.rootpath

    def seconds(item: pytest.Item) -> float:
        try:
            rel = item.path.relative_to(root).as_posix()
        except ValueError:
            return durations.UNKNOWN_S
        return table.get(rel, durations.UNKNOWN_S)

    items.sort(key=lambda it: -seconds(it))  # stable: a file's tests keep their order
