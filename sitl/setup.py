"""What one ArduSub SITL run needs before it starts: the binary, its command line and ports, and the
files it reads (the derived scenario, the defaults file). Pure but for :func:`prepare` and
:func:`write_defaults`, which write into a work folder, and :func:`resolve_binary`, which looks.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sitl import ArdusubError
from sitl.frame import shift_scenario, sim_origin, to_toml
from sitl.wind import wind_params

ARDUSUB_ENV = "ARDUSUB_SITL"
BUILD_HINT = ("build one from ArduPilot's source (https://github.com/ArduPilot/ardupilot): "
              "./waf configure --board sitl && ./waf sub  -> build/sitl/bin/ardusub")
#: instance N listens on TCP 5760+10N .. 5763+10N
BASE_TCP_PORT = 5760
#: BlueROV2-like frame (libraries/SITL/SIM_Submarine.cpp)
MODEL = "vectored"
#: Parameters of the SITL vehicle that the stack sets (besides sub.parm): SIM_WIND_TC, the time
#: constant over which SITL slews a wind change (default 5 s), short so that the current the
#: truth bridge reports is the one acting within about a second.
SITL_DEFAULTS: dict[str, float] = {"SIM_WIND_TC": 0.5}
#: The physics of a run: SITL's own SIM_Submarine (``sitl``) or the project's over ArduPilot's JSON
#: backend (``json``: ``--model JSON:127.0.0.1``, python -m sim.json_physics on UDP 9002 + 10 N).
PHYSICS = ("sitl", "json")
JSON_MODEL = "JSON:127.0.0.1"
#: Parameters of a ``json`` run: SIM_RATE_HZ, the physics frame rate, at ArduSub's 400 Hz loop rate
#: (SITL's default is 1200 Hz). The JSON backend takes no SIM_WIND (it zeroes its wind): the current
#: is the physics' own.
JSON_DEFAULTS: dict[str, float] = {"SIM_RATE_HZ": 400}
#: Parameters of a run without GPS (``deploy.launch --no-gps``), docs/dvl.md "Feeding the autopilot"
#: (as BlueOS's DVL extension sets them): no GPS; EKF3 only, its horizontal position and velocity
#: from external navigation (6: the DVL client's VISION_POSITION_DELTA), its height from the
#: barometer (1); visual odometry over MAVLink; the rangefinder (the DVL's altitude) over MAVLink.
#: The EKF origin is the stack's (SET_GPS_GLOBAL_ORIGIN: the controller's --ekf-origin).
NO_GPS_DEFAULTS: dict[str, float] = {
    "GPS1_TYPE": 0, "EK3_GPS_TYPE": 3, "AHRS_EKF_TYPE": 3, "EK3_ENABLE": 1, "EK2_ENABLE": 0,
    "VISO_TYPE": 1, "EK3_SRC1_POSXY": 6, "EK3_SRC1_VELXY": 6, "EK3_SRC1_POSZ": 1, "RNGFND1_TYPE": 10}


def tcp_ports(instance: int) -> tuple[int, int, int, int]:
    """TCP ports of instance ``instance``: SERIAL0 (unused with --serial0), 5761, SERIAL1, SERIAL2."""
    b = BASE_TCP_PORT + 10 * instance
    return (b, b + 1, b + 2, b + 3)


def serial_port(instance: int, k: int) -> int:
    """The TCP port of SERIALk (k = 1, 2) of instance ``instance``: 5761 + k + 10 N."""
    return tcp_ports(instance)[k + 1]


def sitl_command(binary: Path | str, *, instance: int, home: tuple[float, float], defaults: Sequence[Path],
                 serial0_udp_port: int, speedup: float = 1.0, model: str = MODEL) -> list[str]:
    """The SITL's command line; SERIAL0 sends MAVLink 2 to ``udpclient:127.0.0.1:<serial0_udp_port>``."""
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


def defaults_text(params: Mapping[str, float]) -> str:
    """A SITL defaults file (``NAME VALUE`` lines)."""
    return "".join(f"{k} {float(v):g}\n" for k, v in params.items())


def write_defaults(path: Path, params: Mapping[str, float]) -> Path:
    """Write ``params`` as a SITL defaults file at ``path``; ``path``."""
    path.write_text(defaults_text(params), encoding="utf-8")
    return path


class SerialPorts:
    """The TCP ports of SERIAL1 and SERIAL2 of SITL instance ``instance``."""

    __slots__ = ()
    instance: int

    @property
    def serial1(self) -> int:
        """SERIAL1 (TCP 5762 + 10 N): the truth bridge's, where SIM_STATE can be requested."""
        return serial_port(self.instance, 1)

    @property
    def serial2(self) -> int:
        """SERIAL2 (TCP 5763 + 10 N): a ground station's."""
        return serial_port(self.instance, 2)


@dataclass(frozen=True, slots=True)
class Setup(SerialPorts):
    """Everything written for one ArduSub SITL run."""

    work_dir: Path  # the SITL's working directory (eeprom.bin, logs/)
    scenario: Path  # the derived scenario (start at local 0)
    defaults: Path  # extra defaults file (SIM_WIND_*, current off until the bridge applies it)
    instance: int
    home: tuple[float, float]
    wind: dict[str, float]  # the scenario's current as SIM_WIND_* (applied by the truth bridge); json: {}
    physics: str = "sitl"  # PHYSICS
    no_gps: bool = False  # GPS off, EKF3 on the DVL (NO_GPS_DEFAULTS)

    def command(self, binary: Path, *, serial0_udp_port: int, speedup: float = 1.0) -> list[str]:
        """The SITL's command line for this run (ArduPilot's ``sub.parm``, when found, first)."""
        sub_parm = vehicle_defaults(binary)
        return sitl_command(binary, instance=self.instance, home=self.home,
                            defaults=[*([sub_parm] if sub_parm else []), self.defaults],
                            serial0_udp_port=serial0_udp_port, speedup=speedup,
                            model=JSON_MODEL if self.physics == "json" else MODEL)


def prepare(raw: dict[str, Any], base: Path | None, work_dir: Path, *, instance: int,
            name: str = "scenario", physics: str = "sitl", no_gps: bool = False) -> Setup:
    """Write the derived scenario and the extra defaults file for one SITL run into ``work_dir``.

    ``physics`` ``json``: the defaults file holds :data:`JSON_DEFAULTS` only (no SIM_WIND: the
    current is the JSON physics' own, any of sim.currents' models). ``no_gps``: also
    :data:`NO_GPS_DEFAULTS` (GPS off, EKF3 on the DVL).

    The defaults file sets the wind *model* and direction but speed 0: a disarmed ArduSub drifts
    with the current during the ~30 s until its EKF accepts GUIDED (and the EKF then sets its
    origin wherever the vehicle has drifted to), so the truth bridge sets SIM_WIND_SPD once the
    vehicle holds station in GUIDED (``python -m sitl.truth``).
    """
    if physics not in PHYSICS:
        raise ArdusubError(f"physics must be one of {', '.join(PHYSICS)}, got {physics!r}")
    cur = raw.get("current") or {}
    start = (raw.get("vehicle") or {}).get("start") or []
    wind = {} if physics == "json" else wind_params(
        str(cur.get("model", "uniform")), float(cur.get("speed", 0.0)), float(cur.get("direction_deg", 0.0)),
        float(cur.get("elevation_deg", 0.0)), ndim=len(start))
    work_dir.mkdir(parents=True, exist_ok=True)
    derived = shift_scenario(raw, base)
    scen = work_dir / f"{name}-ardusub.toml"
    scen.write_text("# derived by sitl.frame.shift_scenario: start at local (0, 0)\n" + to_toml(derived),
                    encoding="utf-8")
    params = dict(JSON_DEFAULTS) if physics == "json" else {**SITL_DEFAULTS, **wind, "SIM_WIND_SPD": 0.0}
    if no_gps:
        params.update(NO_GPS_DEFAULTS)
    defaults = write_defaults(work_dir / ("json.parm" if physics == "json" else "current.parm"), params)
    return Setup(work_dir=work_dir, scenario=scen, defaults=defaults, instance=instance,
                 home=sim_origin(raw), wind=wind, physics=physics, no_gps=no_gps)
