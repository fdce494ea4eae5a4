"""Frame conventions of the contract (docs/ICD.md, "Frames and units"), in one place.

Standard library only, so that the pure cores (planner, controller, estimator, the simulator's
physics) can use them.
"""

from __future__ import annotations

import math


def direction_vector(ndim: int, direction_deg: float, elevation_deg: float = 0.0) -> tuple[float, ...]:
    """Unit vector of a direction: ``direction_deg`` from +x (north) towards +y (east); in 3D,
    ``elevation_deg`` positive towards +z (down)."""
    a, e = math.radians(direction_deg), math.radians(elevation_deg)
    if ndim == 2:
        return (math.cos(a), math.sin(a))
    return (math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e))
