"""Path-planning core: Zhu & Yang's bio-inspired neural network planner (method ``paper``) and an exactly
optimal distance-propagating neural activity field (method ``field``, the default).  Pure library, no IO."""

from services.planner.api import PlanningError, PlanResult, plan
from services.planner.field import NeuralField
from services.planner.grid import Grid

__all__ = ["Grid", "NeuralField", "PlanResult", "PlanningError", "plan"]
