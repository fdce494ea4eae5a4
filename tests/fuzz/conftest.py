"""Report how many generated payloads each kind of input received."""

from __future__ import annotations

from typing import Any

from tests.fuzz.strategies import COUNT


def pytest_terminal_summary(terminalreporter: Any) -> None:
    if COUNT:
        terminalreporter.write_sep("-", "fuzz payloads")
        for k, n in sorted(COUNT.items()):
            terminalreporter.write_line(f"{k:>28}: {n}")
        terminalreporter.write_line(f"{'total':>28}: {sum(COUNT.values())}")
