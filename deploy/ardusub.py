"""ArduSub SITL as the stack's vehicle: what the launcher (and the test harness) need to run
ArduPilot's own firmware instead of ``python -m sim``.

Pure helpers (stdlib only, no IO unless the name says so):

- :func:`shift_scenario`: the scenario as the stack sees it when the vehicle boots at its EKF
  origin. ArduSub's local frame has the vehicle at (0, 0) at boot, so the map is placed such that
  local (0, 0) is the scenario's start: ``[map] origin' = origin - start``, ``start' = 0``,
  ``goal' = goal - start`` (``[map] origin`` is the local position of cell (0, 0), default 0).
- :func:`wind_params`: the scenario's uniform ``[current]`` as ArduPilot SITL parameters
  (``SIM_WIND_*``; SIM_WIND_DIR is where the water comes *from*, ``[current] direction_deg``
  where it flows *to*); :func:`current_from_wind` is the inverse (the true current of SITL).
- :func:`local_ned`: a SIM_STATE position (lat/lon in 1e-7 deg, altitude) in the local NED
  frame of a reference point, with ArduPilot's own flat-earth constants (``Location``).
- :func:`sitl_command`, :func:`tcp_ports`: the SITL's command line and ports.

With IO: :func:`write_toml`, :func:`prepare` (writes the derived scenario and the defaults file
into a work folder), :func:`free_instance` (probes TCP ports on 127.0.0.1).
"""

from __future__ import annotations

import copy
import json
import math
import os
import socket
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ARDUSUB_ENV = "ARDUSUB_SITL"
BUILD_HINT = ("build one from ArduPilot's source (https://github.com/ArduPilot/ardupilot): "
              "./waf configure --board sitl && ./waf sub  -> build/sitl/bin/ardusub")
#: SIM_WIND_T = 1 (no lapse). The default (0, square-root law) scales the wind by
#: sqrt(altitude / SIM_WIND_T_ALT) and so gives *no* current below the surface.
WIND_TYPE_NO_LIMIT = 1
#: ArduPilot's Location: metres per 1e-7 degree of latitude (LATLON_TO_M).
LATLON_TO_M = 0.011131884502145034
BASE_TCP_PORT = 5760
#: Parameters of the SITL vehicle that the stack sets (besides sub.parm): SIM_WIND_TC, the time
#: constant over which SITL slews a wind change (default 5 s), short so that the current the
#: truth bridge reports is the one acting within about a second.
SITL_DEFAULTS: dict[str, float] = {"SIM_WIND_TC": 0.5}


class ArdusubError(ValueError):
    """A scenario or option the ArduSub SITL vehicle cannot use; the message says why."""


# --------------------------------------------------------------------- scenario frame
def map_origin(raw: dict[str, Any], ndim: int) -> tuple[float, ...]:
    """``[map] origin`` of a parsed scenario (default all zeros), ``ndim`` coordinates."""
    o = (raw.get("map") or {}).get("origin")
    if o is None:
        return (0.0,) * ndim
    if (not isinstance(o, list) or len(o) not in (ndim, 3) or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in o)):
        raise ArdusubError(f"[map] origin must be a list of {ndim} numbers [m]")
    return tuple(float(x) for x in o[:ndim])


def shift_scenario(raw: dict[str, Any], base: Path | None = None) -> dict[str, Any]:
    """The scenario document ``raw`` (parsed TOML) moved so that its start is local (0, 0(, 0)).

    ``origin' = origin - start``, ``start' = 0``, ``goal' = goal - start``; everything else is
    kept. A relative ``[map] file`` is made absolute against ``base`` (the scenario's folder)
    so that the derived file can live anywhere. Pure: ``raw`` is not modified.
    """
    out = copy.deepcopy(raw)
    veh = out.get("vehicle") or {}
    start = veh.get("start")
    if not isinstance(start, list) or len(start) not in (2, 3):
        raise ArdusubError("[vehicle] start must be a list of 2 or 3 numbers")
    start_v = [float(x) for x in start]
    n = len(start_v)
    origin = map_origin(raw, n)
    m = out.setdefault("map", {})
    m["origin"] = [o - s for o, s in zip(origin, start_v, strict=True)]
    veh["start"] = [0.0] * n
    goal = out.get("goal")
    if isinstance(goal, dict) and isinstance(goal.get("position"), list):
        goal["position"] = [float(g) - s for g, s in zip(goal["position"], start_v, strict=False)]
    f = m.get("file")
    if isinstance(f, str) and base is not None and not Path(f).is_absolute():
        m["file"] = str((base / f).resolve())
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ArdusubError(f"cannot write {v!r} to TOML")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise ArdusubError(f"cannot write a {type(v).__name__} to TOML")


def to_toml(doc: dict[str, Any]) -> str:
    """A scenario document (top-level tables of scalars and lists) as TOML text."""
    lines: list[str] = []
    for k, v in doc.items():
        if not isinstance(v, dict):
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in doc.items():
        if isinstance(v, dict):
            lines += ["", f"[{k}]"]
            for kk, vv in v.items():
                if isinstance(vv, dict):
                    raise ArdusubError(f"nested table [{k}.{kk}] is not supported")
                lines.append(f"{kk} = {_toml_value(vv)}")
    return "\n".join(lines).lstrip("\n") + "\n"


# --------------------------------------------------------------------- current <-> SIM_WIND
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


# --------------------------------------------------------------------- positions
def local_ned(lat_e7: int, lon_e7: int, alt_m: float,
              ref: tuple[int, int, float]) -> tuple[float, float, float]:
    """North, east, down [m] of (lat, lon [1e-7 deg], alt [m]) from ``ref`` (same units), the
    way ArduPilot's ``Location::get_distance_NED`` computes it."""
    lat0, lon0, alt0 = ref
    scale = math.cos(math.radians((lat_e7 + lat0) * 0.5e-7))
    dlon = lon_e7 - lon0
    if dlon > 1_800_000_000:
        dlon -= 3_600_000_000
    elif dlon < -1_800_000_000:
        dlon += 3_600_000_000
    return ((lat_e7 - lat0) * LATLON_TO_M, dlon * LATLON_TO_M * scale, -(alt_m - alt0))


# --------------------------------------------------------------------- the SITL process
def tcp_ports(instance: int) -> tuple[int, int, int, int]:
    """TCP ports of instance ``instance``: SERIAL0 (unused with --serial0), 5761, SERIAL1, SERIAL2."""
    b = BASE_TCP_PORT + 10 * instance
    return (b, b + 1, b + 2, b + 3)


def sitl_command(binary: Path | str, *, instance: int, home: tuple[float, float], defaults: Sequence[Path],
                 serial0_udp_port: int, speedup: float = 1.0, model: str = "vectored") -> list[str]:
    # --wipe: parameters from the defaults files only; an eeprom.bin left in the folder would
    # otherwise keep e.g. a SIM_WIND_SPD set by PARAM_SET in an earlier run (and the vehicle
    # would drift with it before its EKF accepts GUIDED)
    return [str(binary), "--wipe", "--model", model, "--speedup", f"{speedup:g}", "-I", str(instance),
            "--home", f"{home[0]:.7f},{home[1]:.7f},0,0", "--defaults", ",".join(str(d) for d in defaults),
            "--serial0", f"udpclient:127.0.0.1:{serial0_udp_port}"]


def resolve_binary(path: str | Path | None) -> Path:
    """The ArduSub SITL binary: ``path``, else ``$ARDUSUB_SITL``; ArdusubError (one line, with
    how to build one) when neither names an executable file."""
    p = path or os.environ.get(ARDUSUB_ENV)
    if not p:
        raise ArdusubError(f"--sitl ardusub needs the ArduSub SITL binary: give --ardusub PATH or set "
                           f"${ARDUSUB_ENV}; {BUILD_HINT}")
    b = Path(p).expanduser()
    if not (b.is_file() and os.access(b, os.X_OK)):
        raise ArdusubError(f"ArduSub SITL binary {b} is not an executable file; {BUILD_HINT}")
    return b.resolve()


def vehicle_defaults(binary: Path) -> Path | None:
    """ArduPilot's SITL defaults for submarines (``sub.parm``): beside the binary, or where an
    ArduPilot build tree keeps it (``build/sitl/bin/ardusub`` -> ``Tools/autotest/default_params``)."""
    for cand in (binary.parent / "sub.parm",
                 binary.parent.parent.parent.parent / "Tools" / "autotest" / "default_params" / "sub.parm"):
        if cand.is_file():
            return cand
    return None


def _tcp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) != 0


def free_instance(candidates: Sequence[int] | None = None) -> int:
    """An instance number whose TCP ports 5760+10N..5763+10N are free on 127.0.0.1 now.
    Starts from a pid-dependent place so that concurrent users rarely probe the same N."""
    cands = list(candidates) if candidates is not None else list(range(1, 100))
    k = os.getpid() % len(cands)
    for n in cands[k:] + cands[:k]:
        if all(_tcp_free(p) for p in tcp_ports(n)):
            return n
    raise ArdusubError("no ArduSub SITL instance with free TCP ports 5760+10N..5763+10N")


@dataclass(frozen=True, slots=True)
class Setup:
    """Everything written for one ArduSub SITL run."""

    work_dir: Path  # the SITL's working directory (eeprom.bin, logs/)
    scenario: Path  # the derived scenario (start at local 0)
    defaults: Path  # extra defaults file (SIM_WIND_*, current off until the bridge applies it)
    instance: int
    home: tuple[float, float]
    wind: dict[str, float]  # the scenario's current as SIM_WIND_* (applied by the truth bridge)

    @property
    def serial1(self) -> int:
        return tcp_ports(self.instance)[2]

    @property
    def serial2(self) -> int:
        return tcp_ports(self.instance)[3]


def sim_origin(raw: dict[str, Any]) -> tuple[float, float]:
    o = (raw.get("sim") or {}).get("origin", [47.0, 8.0])
    if (not isinstance(o, list) or len(o) != 2 or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in o)
            or not (-89.0 <= o[0] <= 89.0 and -180.0 <= o[1] <= 180.0)):
        raise ArdusubError("[sim] origin must be [latitude, longitude] in degrees")
    return (float(o[0]), float(o[1]))


def prepare(raw: dict[str, Any], base: Path | None, work_dir: Path, *, instance: int,
            name: str = "scenario") -> Setup:
    """Write the derived scenario and the extra defaults file for one SITL run into ``work_dir``.

    The defaults file sets the wind *model* and direction but speed 0: a disarmed ArduSub drifts
    with the current during the ~30 s until its EKF accepts GUIDED (and the EKF then sets its
    origin wherever the vehicle has drifted to), so the truth bridge sets SIM_WIND_SPD once the
    vehicle holds station in GUIDED (``python -m sim.sitl_truth``).
    """
    cur = raw.get("current") or {}
    start = (raw.get("vehicle") or {}).get("start") or []
    wind = wind_params(str(cur.get("model", "uniform")), float(cur.get("speed", 0.0)),
                       float(cur.get("direction_deg", 0.0)), float(cur.get("elevation_deg", 0.0)),
                       ndim=len(start))
    work_dir.mkdir(parents=True, exist_ok=True)
    derived = shift_scenario(raw, base)
    scen = work_dir / f"{name}-ardusub.toml"
    scen.write_text("# derived by deploy.ardusub.shift_scenario: start at local (0, 0)\n" + to_toml(derived),
                    encoding="utf-8")
    defaults = work_dir / "current.parm"
    boot = {**SITL_DEFAULTS, **wind, "SIM_WIND_SPD": 0.0}
    defaults.write_text("".join(f"{k} {v:g}\n" for k, v in boot.items()), encoding="utf-8")
    return Setup(work_dir=work_dir, scenario=scen, defaults=defaults, instance=instance,
                 home=sim_origin(raw), wind=wind)
