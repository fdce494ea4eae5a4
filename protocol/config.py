"""The vehicle configuration file (``deploy/vehicle.toml``), read by every service and the CLI.

One TOML file per vehicle says what is true of that vehicle and its computer: its id, its
router endpoints and credentials, its MAVLink link, the speeds, rates and tolerances of each
service, what its velocity setpoints mean, and logging. It is not a scenario file
(``protocol.scenario``: the simulated world and the mission).

Every key maps onto existing command-line options of the processes that use it (:data:`KEYS`),
so the precedence is built in: built-in default < configuration file < command line. The file's
values become the argparse defaults of a process's parser (:func:`parse`), and an option given
on the command line wins. A value is checked by the same type function the option uses, plus
the kind and range written here; an unknown section or key, a value of the wrong kind or out of
range raises :class:`ConfigError`, whose message names the file, the section and the key::

    deploy/vehicle.toml: [controller] max_sped: unknown key (known: compensation, ...)

Standard library only (``tomllib``, or ``tomli`` on Python 3.10).
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from protocol import keys
from protocol.messages import PLAN_COSTS, VELOCITY_SEMANTICS

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

SERVICES = ("planner", "estimator", "controller", "sim")
"""The processes that read the whole file; ``cli`` (``uuv``) reads the vehicle id, the router
endpoints and the credentials, ``launch`` the vehicle id."""

LOG_LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")

KINDS = ("str", "int", "float", "bool", "path", "strings", "floats")


class ConfigError(ValueError):
    """A vehicle configuration file that cannot be used; the message names the file and key."""


@dataclass(frozen=True, slots=True)
class Key:
    """One key of the file: ``[section] name``, its kind, unit and meaning, and the argparse
    destination it sets in each process (``targets``: process -> dest)."""

    section: str
    name: str
    kind: str
    doc: str
    targets: Mapping[str, str]
    unit: str = ""
    choices: tuple[str, ...] = ()
    lo: float | None = None  # inclusive lower bound (numbers)
    hi: float | None = None  # inclusive upper bound (numbers)
    positive: bool = False  # > 0
    invert: bool = False  # a bool key that sets a store_true option to its negation
    length: tuple[int, ...] = ()  # allowed list lengths (floats)
    check: Callable[[Any], Any] | None = None  # raises ValueError with the reason

    @property
    def label(self) -> str:
        return f"[{self.section}] {self.name}"


#: processes that read the shared sections ([vehicle] id, [zenoh], [logging]) and their own section
#: only: the DVL client (services.dvl)
PERIPHERALS = ("dvl",)


def _all(dest: str, *more: str) -> dict[str, str]:
    return {s: dest for s in (*SERVICES, *PERIPHERALS, *more)}


def _one(service: str, dest: str) -> dict[str, str]:
    return {service: dest}


KEYS: tuple[Key, ...] = (
    # ------------------------------------------------------------------ vehicle
    Key("vehicle", "id", "str", "vehicle id: the {v} of every key uuv/{v}/...",
        _all("vehicle", "cli", "launch"), check=keys.check_vehicle),
    Key("vehicle", "velocity_semantics", "str", "what the vehicle takes a velocity setpoint to mean "
        "(the controller's --velocity-semantics, the estimator's --semantics)",
        {"controller": "velocity_semantics", "estimator": "semantics"}, choices=VELOCITY_SEMANTICS),
    Key("vehicle", "arrival_tolerance", "float", "the goal is reached within this distance of the plan's "
        "end (the planner's and the controller's --tolerance)", {"planner": "tolerance", "controller":
        "tolerance"}, unit="m", positive=True),
    Key("vehicle", "radius", "float", "the hull's circumscribed radius: the simulator's collision rule and "
        "the planner's inflation of the map (0: a point vehicle); default: the scenario's [vehicle] radius, "
        "else 0", {"planner": "radius", "sim": "radius"}, unit="m", lo=0.0, hi=100.0),
    # ------------------------------------------------------------------ zenoh
    Key("zenoh", "mode", "str", "zenoh session mode", _all("mode"), choices=("client", "peer")),
    Key("zenoh", "connect", "strings", "router endpoints to connect to", _all("connect", "cli")),
    Key("zenoh", "listen", "strings", "endpoints to listen on (peer mode)", _all("listen")),
    Key("zenoh", "config", "path", "zenoh json5 configuration file, applied before the keys above",
        _all("zenoh_config")),
    Key("zenoh", "credentials", "path", "'user:password' file for an authenticating router",
        _all("credentials", "cli")),
    # ------------------------------------------------------------------ mavlink
    Key("mavlink", "url", "str", "the controller's connection string to the vehicle (pymavlink)",
        _one("controller", "mavlink")),
    Key("mavlink", "signing_key", "path", "MAVLink 2 signing key file (32 raw bytes or 64 hex characters), "
        "the same on both ends", {"controller": "signing_key", "sim": "signing_key"}),
    Key("mavlink", "source_system", "int", "MAVLink system id of the controller (never the ground "
        "station's)", _one("controller", "source_system"), lo=1, hi=255),
    Key("mavlink", "source_component", "int", "MAVLink component id of the controller",
        _one("controller", "source_component"), lo=1, hi=255),
    Key("mavlink", "tlog", "path", "keep every MAVLink packet the controller sends and receives in this "
        ".tlog file", _one("controller", "tlog")),
    # ------------------------------------------------------------------ planner
    Key("planner", "speed", "float", "default desired speed |v_d| of a goal without one",
        _one("planner", "speed"), unit="m/s", positive=True),
    Key("planner", "max_speed", "float", "fastest goal speed accepted", _one("planner", "max_speed"),
        unit="m/s", positive=True),
    Key("planner", "smooth", "bool", "any-angle line-of-sight smoothing of the plan",
        _one("planner", "smooth")),
    Key("planner", "cost", "str", "planning cost of a goal without one: distance, time or energy (in the "
        "estimated current; docs/planner.md)", _one("planner", "cost"), choices=PLAN_COSTS),
    Key("planner", "field_bias", "bool", "shift a CurrentField by the difference between the current "
        "estimate and the field at the vehicle (a forecast's bias; docs/planner.md)",
        _one("planner", "field_bias")),
    Key("planner", "clearance", "float", "margin the plan keeps beyond the vehicle's radius from every "
        "obstacle; default: the scenario's [planner] clearance, else 0", _one("planner", "clearance"),
        unit="m", lo=0.0, hi=100.0),
    Key("planner", "deviation", "float", "re-plan when the vehicle is farther than this from the plan",
        _one("planner", "deviation"), unit="m", positive=True),
    Key("planner", "state_file", "path", "persist the current goal here (re-adopted after a restart)",
        _one("planner", "state_file")),
    Key("planner", "republish", "float", "re-send the current plan every this many seconds",
        _one("planner", "republish"), unit="s", positive=True),
    Key("planner", "max_payload", "int", "size limit of a goal or map update", _one("planner", "max_payload"),
        unit="bytes", lo=1),
    Key("planner", "compile_above", "int", "a map of more cells plans with the numba-compiled kernels (their "
        "compilation or cache load started at boot), a smaller one with the plain ones, numba never "
        "loaded (docs/planner.md, \"Cold start and memory\")", _one("planner", "compile_above"),
        unit="cells", lo=0),
    # ------------------------------------------------------------------ estimator
    Key("estimator", "rate", "float", "CurrentEstimate publication rate", _one("estimator", "rate"),
        unit="Hz"),
    Key("estimator", "tau", "float", "vehicle velocity time constant, 0 = ideal", _one("estimator", "tau"),
        unit="s"),
    Key("estimator", "q", "float", "process noise density of the current", _one("estimator", "q"),
        unit="m^2/s^3"),
    Key("estimator", "r", "float", "measurement noise variance", _one("estimator", "r"), unit="m^2/s^2"),
    Key("estimator", "max_speed", "float", "vehicle top speed through the water",
        _one("estimator", "max_speed"), unit="m/s"),
    Key("estimator", "stale", "float", "the estimate is invalid after this long without navigation",
        _one("estimator", "stale"), unit="s"),
    Key("estimator", "ndim", "int", "the map's dimension, that of the estimate (a plan of another "
        "dimension overrides it)",
        _one("estimator", "ndim")),
    Key("estimator", "model", "path", "thrust model file", _one("estimator", "model")),
    Key("estimator", "dvl_sigma", "float", "DVL water-track noise, 1-sigma per axis",
        _one("estimator", "dvl_sigma"), unit="m/s"),
    Key("estimator", "thrust_sigma", "float", "thrust model error, 1-sigma per axis",
        _one("estimator", "thrust_sigma"), unit="m/s"),
    Key("estimator", "mass", "float", "mass of the thrust model's acceleration correction, 0 = off",
        _one("estimator", "mass"), unit="kg"),
    Key("estimator", "drag_fit", "bool", "refine the thrust model's drag coefficients from a DVL water "
        "track and use them when the thrust model is the source (docs/currents.md)",
        _one("estimator", "no_drag_fit"), invert=True),
    Key("estimator", "force_rel_sigma", "float", "the thrust model's force balance trusted to this fraction "
        "of the force, 1-sigma (its bias, added to the reported sigma), 0 = off; default 0.2",
        _one("estimator", "force_rel_sigma")),
    Key("estimator", "force_sigma", "float", "... and to this force, 0 = off; default the thrust model's "
        "calibration residual",
        _one("estimator", "force_sigma"), unit="N"),
    Key("estimator", "thruster_rel_sigma", "float", "each thruster's thrust trusted to this fraction, "
        "1-sigma, on every axis it pushes along, 0 = off", _one("estimator", "thruster_rel_sigma")),
    # ------------------------------------------------------------------ controller
    Key("controller", "rate", "float", "setpoint rate", _one("controller", "rate"), unit="Hz"),
    Key("controller", "max_speed", "float", "top speed through the water", _one("controller", "max_speed"),
        unit="m/s"),
    Key("controller", "compensation", "bool", "send v_plan = v_d - v_cur (false: v_d as is, the paper's "
        "BNNP baseline)", _one("controller", "no_compensation"), invert=True),
    Key("controller", "infeasible", "str", "when no positive speed along the path is reachable",
        _one("controller", "infeasible")),
    Key("controller", "on_override", "str", "someone else changed the mode or disarmed during a goal: "
        "suspend it (until `uuv resume`) or abort it", _one("controller", "on_override")),
    Key("controller", "heading", "str", "heading commanded when the goal gives none: free (the vehicle "
        "keeps its own) or path (face along the path)", _one("controller", "heading")),
    Key("controller", "frame", "str", "frame of the velocity setpoints: local_ned, or body_frd (ArduSub "
        "4.5+)", _one("controller", "frame")),
    Key("controller", "setpoint", "str", "what is sent: velocity, or position_velocity (the path point "
        "nearest the vehicle as a position target, the velocity as feed-forward; over_ground only); "
        "default by the velocity semantics", _one("controller", "setpoint"),
        choices=("velocity", "position_velocity")),
    Key("controller", "depth", "float", "fly 2D plans at this depth below the local origin (default: the "
        "depth the vehicle has when sending begins)", _one("controller", "depth"), unit="m",
        lo=0.0, hi=11000.0),
    Key("controller", "current_stale", "float", "estimate age that raises a warning",
        _one("controller", "current_stale"), unit="s"),
    Key("controller", "current_hold", "float", "estimate age after which the current is unknown (hold)",
        _one("controller", "current_hold"), unit="s"),
    Key("controller", "uncertainty_gain", "float", "slow down for an uncertain current: v_d scaled by "
        "max(0, 1 - K max(0, sigma - floor) / speed), 0 = off", _one("controller", "uncertainty_gain")),
    Key("controller", "uncertainty_floor", "float", "sigma of a settled estimate, which costs no speed",
        _one("controller", "uncertainty_floor"), unit="m/s"),
    Key("controller", "sigma_growth", "float", "the estimate's sigma grows this much per second of its age",
        _one("controller", "sigma_growth"), unit="m/s per s"),
    Key("controller", "nav_slow_ratio", "float", "the autopilot EKF's horizontal position test ratio above "
        "which the controller slows (docs/faults.md, Navigation quality)",
        _one("controller", "nav_slow_ratio")),
    Key("controller", "nav_hold_ratio", "float", "the ratio at which it holds (zero velocity, the goal kept)",
        _one("controller", "nav_hold_ratio")),
    Key("controller", "dvl_timeout", "float", "when the autopilot navigates on a DVL (EK3 external "
        "navigation): no valid bottom track for this long holds the vehicle, 0 = never",
        _one("controller", "dvl_timeout"), unit="s"),
    Key("controller", "link_timeout", "float", "no vehicle HEARTBEAT for this long: link lost",
        _one("controller", "link_timeout"), unit="s"),
    Key("controller", "ekf_origin", "floats", "EKF origin to set when the vehicle has none "
        "[lat deg, lon deg(, alt m)]", _one("controller", "ekf_origin"), length=(2, 3)),
    Key("controller", "fs_pilot_input", "int", "set ArduSub's FS_PILOT_INPUT (0, 1, 2) when the vehicle "
        "appears", _one("controller", "fs_pilot_input")),
    Key("controller", "autopilot_text_period", "float", "the same autopilot STATUSTEXT becomes an event "
        "at most once per this", _one("controller", "autopilot_text_period"), unit="s"),
    # ------------------------------------------------------------------ sim
    Key("sim", "mavlink", "str", "the simulator's connection string (pymavlink)", _one("sim", "mavlink")),
    Key("sim", "gcs", "strings", "more MAVLink endpoints of the simulator for a ground station, as "
        "ArduSub's spare serial ports (pymavlink, e.g. [\"udpin:127.0.0.1:14551\"])", _one("sim", "gcs")),
    Key("sim", "system_id", "int", "MAVLink system id of the simulated vehicle", _one("sim", "system_id"),
        lo=1, hi=255),
    Key("sim", "rate", "float", "physics and MAVLink loop rate", _one("sim", "rate"), unit="Hz"),
    Key("sim", "truth_hz", "float", "Truth publication rate", _one("sim", "truth_hz"), unit="Hz"),
    Key("sim", "ekf_delay", "float", "seconds after boot without a position estimate (GUIDED refused); "
        "default: the scenario's [sim] ekf_delay_s, else 2", _one("sim", "ekf_delay"), unit="s",
        lo=0, hi=600),
    Key("sim", "dvl_port", "int", "serve the simulated DVL A50 on 127.0.0.1:PORT (0: any free port); "
        "default: the scenario's [sim] dvl_port, else none", _one("sim", "dvl_port"), lo=0, hi=65535),
    # ------------------------------------------------------------------ dvl
    Key("dvl", "host", "str", "the DVL's address (Water Linked TCP JSON protocol)", _one("dvl", "host")),
    Key("dvl", "port", "int", "the DVL's TCP port", _one("dvl", "port"), lo=1, hi=65535),
    Key("dvl", "tracking", "str", "on each connection keep the DVL's range mode, or set bottom tracking "
        "(auto) or water tracking (wt)", _one("dvl", "tracking"), choices=("keep", "bottom", "water")),
    Key("dvl", "silence", "float", "the DVL link is lost after this long without data",
        _one("dvl", "silence"), unit="s", positive=True),
    Key("dvl", "mavlink", "str", "feed the autopilot's EKF on this MAVLink link (VISION_POSITION_DELTA, "
        "DISTANCE_SENSOR)", _one("dvl", "mavlink")),
    Key("dvl", "feed_autopilot", "bool", "feed the autopilot with [dvl] mavlink (false: another feeder "
        "such as BlueOS's DVL extension does)", _one("dvl", "no_feed_autopilot"), invert=True),
    Key("dvl", "heading_offset", "float", "the autopilot's heading error (its heading minus the true one, "
        "clockwise positive), taken out of the displacements fed to it", _one("dvl", "heading_offset"),
        unit="deg", lo=-30.0, hi=30.0),
    # ------------------------------------------------------------------ logging
    Key("logging", "level", "str", "log level", _all("log_level"), choices=LOG_LEVELS),
    Key("logging", "json", "bool", "one JSON object per line on stderr (time, level, service, vehicle, "
        "logger, message) instead of text", _all("log_json")),
)

#: keys that moved: (section, name) -> the key that replaces it
MOVED: dict[tuple[str, str], str] = {
    ("estimator", "semantics"): "[vehicle] velocity_semantics",
    ("controller", "velocity_semantics"): "[vehicle] velocity_semantics",
    ("planner", "tolerance"): "[vehicle] arrival_tolerance",
    ("controller", "tolerance"): "[vehicle] arrival_tolerance",
}

SECTIONS: dict[str, dict[str, Key]] = {}
for _k in KEYS:
    SECTIONS.setdefault(_k.section, {})[_k.name] = _k


@dataclass(frozen=True, slots=True)
class VehicleConfig:
    """A loaded, checked vehicle file: ``values[(section, name)]`` for the keys it sets."""

    path: Path | None = None
    values: Mapping[tuple[str, str], Any] = field(default_factory=dict)

    def get(self, section: str, name: str, default: Any = None) -> Any:
        return self.values.get((section, name), default)

    def for_process(self, process: str) -> list[tuple[Key, Any]]:
        """The keys of the file that ``process`` uses, with their values."""
        return [(SECTIONS[s][n], v) for (s, n), v in self.values.items() if process in SECTIONS[s][n].targets]

    def where(self, key: Key) -> str:
        return f"{self.path if self.path is not None else '<config>'}: {key.label}"


def _check_value(key: Key, value: Any, where: str, base: Path | None) -> Any:
    def bad(msg: str) -> ConfigError:
        return ConfigError(f"{where}: {msg}")

    def number(x: Any) -> float:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise bad(f"expected a finite number, got {x!r}")
        return float(x)

    kind = key.kind
    if kind == "bool":
        if not isinstance(value, bool):
            raise bad(f"expected true or false, got {value!r}")
        return value
    if kind in ("str", "path"):
        if not isinstance(value, str) or not value:
            raise bad(f"expected a non-empty string, got {value!r}")
        if key.choices and value.upper() not in key.choices and value not in key.choices:
            raise bad(f"must be one of {', '.join(key.choices)}, got {value!r}")
        if kind == "path":
            p = Path(value).expanduser()
            return p if p.is_absolute() or base is None else base / p
        if key.check is not None:
            try:
                key.check(value)
            except ValueError as exc:
                raise bad(str(exc)) from exc
        return value
    if kind == "strings":
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise bad(f"expected a list of strings, e.g. [\"tcp/127.0.0.1:7447\"], got {value!r}")
        return list(value)
    if kind == "floats":
        if not isinstance(value, list):
            raise bad(f"expected a list of numbers, got {value!r}")
        vals = [number(v) for v in value]
        if key.length and len(vals) not in key.length:
            raise bad(f"expected {' or '.join(map(str, key.length))} numbers, got {len(vals)}")
        return vals
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad(f"expected an integer, got {value!r}")
        x: float = value
    else:  # float
        x = number(value)
    unit = f" {key.unit}" if key.unit else ""
    if key.positive and not x > 0:
        raise bad(f"must be > 0{unit}, got {value!r}")
    if key.lo is not None and x < key.lo:
        raise bad(f"must be >= {key.lo:g}{unit}, got {value!r}")
    if key.hi is not None and x > key.hi:
        raise bad(f"must be <= {key.hi:g}{unit}, got {value!r}")
    return value if kind == "int" else float(value)


def from_mapping(data: Mapping[str, Any], path: Path | None = None) -> VehicleConfig:
    """Check ``data`` (a parsed TOML document) against :data:`KEYS`."""
    name = str(path) if path is not None else "<config>"
    base = path.parent if path is not None else None
    values: dict[tuple[str, str], Any] = {}
    for section, table in data.items():
        if section not in SECTIONS:
            raise ConfigError(f"{name}: [{section}]: unknown section (known: {', '.join(SECTIONS)})")
        if not isinstance(table, dict):
            raise ConfigError(f"{name}: {section}: must be a table [{section}], got {table!r}")
        known = SECTIONS[section]
        for k, v in table.items():
            if (section, k) in MOVED:
                raise ConfigError(f"{name}: [{section}] {k}: moved to {MOVED[(section, k)]}")
            if k not in known:
                raise ConfigError(f"{name}: [{section}] {k}: unknown key (known: {', '.join(known)})")
            values[(section, k)] = _check_value(known[k], v, f"{name}: [{section}] {k}", base)
    return VehicleConfig(path=path, values=values)


def load(path: Path | str) -> VehicleConfig:
    """Read and check a vehicle file; :class:`ConfigError` names the file and the key."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read the configuration file: {exc.strerror or exc}; "
                          "give --config an existing file") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from exc
    return from_mapping(data, p)


# --------------------------------------------------------------------------- argparse
def add_arguments(parser: argparse.ArgumentParser, *, log_level: str = "INFO") -> None:
    """``--config FILE``, ``--log-level`` and ``--log-json``: the options every process shares."""
    parser.add_argument("--config", type=Path, default=None, metavar="FILE",
                        help="vehicle configuration file (deploy/vehicle.toml); command-line options "
                             "override it")
    parser.add_argument("--log-level", type=str.upper, choices=LOG_LEVELS, default=log_level,
                        help="log level (default %(default)s)")
    parser.add_argument("--log-json", action="store_true",
                        help="log one JSON object per line on stderr (for log shippers)")


def _actions(parser: argparse.ArgumentParser) -> list[tuple[argparse.ArgumentParser, argparse.Action]]:
    """Every (parser, action) pair of ``parser`` and its subcommands."""
    out: list[tuple[argparse.ArgumentParser, argparse.Action]] = []
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub in dict.fromkeys(a.choices.values()):
                out += _actions(sub)
        else:
            out.append((parser, a))
    return out


def _convert(key: Key, value: Any, action: argparse.Action, where: str) -> Any:
    """``value`` as the option's own type function would make it from the command line."""
    if isinstance(action, (argparse._StoreTrueAction, argparse._StoreFalseAction)):
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return (not value) if key.invert else value
    if isinstance(action, argparse._AppendAction):
        return list(value)
    if isinstance(value, Path):
        text = str(value)
    elif isinstance(value, list):
        text = ",".join(repr(v) if isinstance(v, float) else str(v) for v in value)
    else:
        text = repr(value) if isinstance(value, float) else str(value)
    conv = action.type
    try:
        out = conv(text) if callable(conv) else text
    except (argparse.ArgumentTypeError, ValueError, TypeError) as exc:
        raise ConfigError(f"{where}: {exc}") from exc
    if action.choices is not None and out not in action.choices:
        raise ConfigError(f"{where}: must be one of {', '.join(map(str, action.choices))}, got {value!r}")
    return out


def apply(parser: argparse.ArgumentParser, process: str, cfg: VehicleConfig) -> dict[str, Any]:
    """Make the file's values the defaults of ``parser`` (and of its subcommands) for
    ``process``; returns the values of repeatable options (``append``), which the caller sets
    after parsing when the command line gave none (:func:`parse`)."""
    appended: dict[str, Any] = {}
    by_dest: dict[str, list[tuple[argparse.ArgumentParser, argparse.Action]]] = {}
    for owner, action in _actions(parser):
        by_dest.setdefault(action.dest, []).append((owner, action))
    for key, value in cfg.for_process(process):
        dest = key.targets[process]
        for owner, action in by_dest.get(dest, []):
            converted = _convert(key, value, action, cfg.where(key))
            if isinstance(action, argparse._AppendAction):
                appended[dest] = converted
            else:
                owner.set_defaults(**{dest: converted})
    return appended


def config_path(argv: Sequence[str]) -> Path | None:
    """The ``--config FILE`` of ``argv`` (None when absent)."""
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--config", type=Path, default=None)
    known, _ = pre.parse_known_args(list(argv))
    return known.config if isinstance(known.config, Path) else None


def parse(parser: argparse.ArgumentParser, process: str, argv: Sequence[str]) -> argparse.Namespace:
    """Parse ``argv`` with ``parser`` over the defaults of the ``--config`` file for
    ``process``: built-in default < file < command line. A bad file is one line on stderr and
    exit status 2 (like any usage error)."""
    path = config_path(argv)
    appended: dict[str, Any] = {}
    if path is not None:
        try:
            appended = apply(parser, process, load(path))
        except ConfigError as exc:
            print(f"{parser.prog}: {exc}", file=sys.stderr)
            raise SystemExit(2) from exc
    ns = parser.parse_args(list(argv))
    for dest, value in appended.items():
        if getattr(ns, dest, None) is None:
            setattr(ns, dest, value)
    return ns
