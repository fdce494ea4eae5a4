"""Path-planning core: Zhu & Yang's bio-inspired neural network planner (method ``paper``) and an exactly
optimal distance-propagating neural activity field (method ``field``, the default).  Pure library, no IO.

Importing the package (or ``services.planner.grid``, ``paper``, ``smooth``, ``result``) does not import numba:
only ``NeuralField`` (``services.planner.field`` and its compiled ``_kernels``) needs it, and it is imported
on first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from services.planner.api import plan
from services.planner.grid import Grid
from services.planner.result import PlanningError, PlanResult

if TYPE_CHECKING:
    from services.planner.field import NeuralField

__all__ = ["Grid", "NeuralField", "PlanResult", "PlanningError", "plan"]


def __getattr__(name: str) -> Any:
    if name == "NeuralField":
        from services.planner.field import NeuralField

        return NeuralField
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
