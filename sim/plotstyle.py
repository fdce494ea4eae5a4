"""One look for every picture of the project: the paper's figures (``python -m sim.paper --plot``)
and mission plots (``uuv plot``). Axes as the paper's: x (north) to the right, y (east) up.

Imported only by plotting code (needs the optional extra ``.[plot]``, matplotlib).
"""

from __future__ import annotations

from typing import Any

import numpy as np

PLAN: dict[str, Any] = {"color": "k", "lw": 2.0}
TRUE_TRACK: dict[str, Any] = {"color": "tab:orange", "lw": 1.5}
EST_TRACK: dict[str, Any] = {"color": "tab:blue", "lw": 1.0, "ls": "--"}
NEURONS: dict[str, Any] = {"marker": "x", "ls": "none", "color": "tab:orange", "ms": 3}
CURRENT: dict[str, Any] = {"color": "tab:cyan", "angles": "xy", "scale_units": "xy", "scale": 0.25,
                           "width": 0.004}
COLLISION: dict[str, Any] = {"marker": "X", "ls": "none", "color": "tab:red", "ms": 8}
START: dict[str, Any] = {"marker": "o", "ls": "none", "color": "tab:green", "ms": 5}
GOAL: dict[str, Any] = {"marker": "*", "ls": "none", "color": "tab:red", "ms": 10}
SERIES: list[dict[str, Any]] = [{"color": c, "lw": 1.2} for c in ("tab:blue", "tab:orange", "tab:green")]
TRUTH_SERIES: dict[str, Any] = {"lw": 1.0, "ls": ":"}
OBSTACLES = "Greys"


def draw_occupancy(ax: Any, occ: np.ndarray, cell_size: float = 1.0, origin: Any = None,
                   offset: float = 0.0) -> None:
    """A 2D occupancy grid ``occ[x, y]`` as grey cells; cell (i, j) is centred at
    ``origin + (i, j) * cell_size + offset`` [m] (``offset`` 1 for the paper's 1-based axes)."""
    o = np.zeros(2) if origin is None else np.asarray(origin, dtype=float)[:2]
    half = cell_size / 2
    ax.imshow(np.asarray(occ).T, origin="lower", cmap=OBSTACLES, vmin=0, vmax=1.5,
              extent=(o[0] + offset - half, o[0] + offset + occ.shape[0] * cell_size - half,
                      o[1] + offset - half, o[1] + offset + occ.shape[1] * cell_size - half))
