"""The scenario's uniform ``[current]`` as ArduPilot SITL's ``SIM_WIND_*`` parameters, and back.
``SIM_WIND_DIR`` is where the water comes *from*, ``[current] direction_deg`` where it flows *to*
(libraries/SITL/SIM_Aircraft.cpp, ``update_wind``). Pure (stdlib).
"""

from __future__ import annotations

import math

from sitl import ArdusubError

#: SIM_WIND_T = 1 (no lapse). The default (0, square-root law) scales the wind by
#: sqrt(altitude / SIM_WIND_T_ALT) and so gives *no* current below the surface.
WIND_TYPE_NO_LIMIT = 1
#: every parameter :func:`wind_params` sets (the truth bridge reads them back; one missing there and
#: the scenario's current never matches, so the bridge would set it again every second)
WIND_PARAMS = ("SIM_WIND_SPD", "SIM_WIND_DIR", "SIM_WIND_DIR_Z", "SIM_WIND_T", "SIM_WIND_TURB")


def wind_params(model: str, speed: float, direction_deg: float, elevation_deg: float = 0.0,
                ndim: int = 2) -> dict[str, float]:
    """``SIM_WIND_*`` for a uniform current flowing towards ``direction_deg`` (from +x north
    towards +y east) at ``speed`` [m/s]; 3D: ``elevation_deg`` positive down."""
    if model != "uniform":
        raise ArdusubError(f"[current] model {model!r}: ArduSub SITL simulates a uniform current "
                           "only (SIM_WIND_*); use model = \"uniform\" or --sitl sim")
    if not (math.isfinite(speed) and speed >= 0.0):
        raise ArdusubError(f"[current] speed must be >= 0, got {speed!r}")
    p = {"SIM_WIND_T": float(WIND_TYPE_NO_LIMIT), "SIM_WIND_SPD": float(speed),
         "SIM_WIND_DIR": round((direction_deg + 180.0) % 360.0, 6), "SIM_WIND_TURB": 0.0,
         # SITL: flow_down = -sin(DIR_Z) * SPD (it negates its "wind" vector)
         "SIM_WIND_DIR_Z": -float(elevation_deg) if ndim == 3 else 0.0}
    return p


def current_from_wind(speed: float, direction_deg: float,
                      dir_z_deg: float = 0.0) -> tuple[float, float, float]:
    """The water velocity (north, east, down) [m/s] that SITL's SIM_WIND_SPD/DIR/DIR_Z give
    (libraries/SITL/SIM_Aircraft.cpp, ``update_wind``: the flow is minus the "from" vector)."""
    a, e = math.radians(direction_deg), math.radians(dir_z_deg)
    return (-speed * math.cos(a) * math.cos(e), -speed * math.sin(a) * math.cos(e), -speed * math.sin(e))
