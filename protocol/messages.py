"""Message schemas of the contract (docs/ICD.md, "Payloads").

Every message is a frozen, slotted, keyword-only dataclass that validates itself on
construction and raises :class:`ProtocolError` with a message naming the field and the fix.
Wire form: a msgpack map with string keys (encoding ``application/msgpack``); Goal and
MapUpdate are also accepted as JSON text (see :mod:`protocol.codec`).

Vectors are tuples of 2 or 3 floats in the vehicle's local NED frame (x north, y east, z down) [m] or
[m/s]; stamps are UNIX time [s]. Unknown fields are ignored on decode (forward
compatibility); :func:`unknown_fields` lists them so a service can warn once.
"""

from __future__ import annotations

import base64
import binascii
import math
from dataclasses import dataclass, field, fields
from enum import Enum
from typing import Any, ClassVar, TypeVar

import numpy as np

from protocol.errors import ProtocolError

SCHEMA = 1
MAX_SPEED = 20.0  # [m/s] anything faster is not a UUV command
MAX_ID_LEN = 128
MAX_WAYPOINTS = 1_000_000
MAX_MAP_CELLS = 100_000
#: positions per MapUpdate in :func:`split_map_update`: 20,000 3D positions are about 0.56 MB of
#: msgpack (2D: 0.38 MB), well inside the default 1 MiB input limit (protocol.codec.MAX_PAYLOAD),
#: which holds about 37,000 3D or 55,000 2D positions
MAP_UPDATE_CHUNK = 20_000
#: [m] arrival at a goal: the vehicle's NavState position within this of the plan's last waypoint
#: (docs/ICD.md, "Arrival"); the default of the planner's and the controller's ``--tolerance``
ARRIVAL_TOLERANCE = 0.25

Vec = tuple[float, ...]


class _StrEnum(str, Enum):
    """A ``str`` enum (``enum.StrEnum`` of Python 3.11): its value in ``str()`` and f-strings."""

    def __str__(self) -> str:
        return str(self.value)

    def __format__(self, spec: str) -> str:
        return format(str(self.value), spec)


class VelocitySemantics(_StrEnum):
    """What a vehicle takes a velocity setpoint to mean (docs/ICD.md, "Velocity semantics"):
    ``over_ground`` (ArduSub's GUIDED: a velocity over the ground, its own loop rejects the
    current) or ``water_relative`` (a velocity through the water: the paper's idealised vehicle).
    A ``str``: the value is the string on the wire and in TOML and JSON files."""

    OVER_GROUND = "over_ground"
    WATER_RELATIVE = "water_relative"


#: The one default velocity semantics: the scenario's ``[vehicle] velocity_semantics``, the
#: vehicle file's, the controller's ``--velocity-semantics``, the estimator's ``--semantics``
#: and the simulator's vehicle (the vehicle is ArduSub's).
DEFAULT_VELOCITY_SEMANTICS = VelocitySemantics.OVER_GROUND
#: Every velocity semantics, as strings (argparse choices, config checks, messages).
VELOCITY_SEMANTICS: tuple[str, ...] = tuple(s.value for s in VelocitySemantics)


class EstimateSource(_StrEnum):
    """CurrentEstimate.source: the through-water velocity behind the estimate (a DVL water
    track, the thrust-drag model from the motor PWMs, the commanded velocity of a water-relative
    vehicle, or nothing fused recently). A ``str``, like :class:`VelocitySemantics`."""

    DVL = "dvl"
    THRUST_MODEL = "thrust_model"
    COMMAND = "command"
    NONE = "none"


#: CurrentEstimate.source values, as strings.
ESTIMATE_SOURCES: tuple[str, ...] = tuple(s.value for s in EstimateSource)

LEVELS = ("info", "warning", "error")
#: The event kinds of docs/ICD.md ("Event kinds"); tests/unit/protocol/test_messages.py holds the ICD,
#: this list and the kinds the services raise to each other. An Event of another kind is still
#: decoded (a newer sender may know more kinds).
EVENT_KINDS = (
    "goal_accepted",
    "goal_rejected",
    "plan_ready",
    "no_path",
    "goal_reached",
    "goal_cancelled",
    "map_updated",
    "map_rejected",
    "collision",
    "failsafe",
    "warning",
    "error",
    "engaged",
    "autopilot",
    "started",
    "stopped",
    "current_set",
    "override",
    "resumed",
    "dvl",
    "current_field",
)

T = TypeVar("T", bound="Message")


# --------------------------------------------------------------------------- field checks
def _fail(name: str, what: str) -> ProtocolError:
    return ProtocolError(f"field '{name}': {what}", field=name)


def check_float(name: str, value: Any, *, lo: float = -math.inf, hi: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(name, f"expected a number, got {type(value).__name__} {value!r:.40}")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond float range (JSON allows any number of digits)
        raise _fail(name, f"must lie in [{lo:g}, {hi:g}], got an integer of "
                          f"{int(value).bit_length()} bits") from None
    if not math.isfinite(x):
        raise _fail(name, f"must be a finite number, got {x!r}")
    if not lo <= x <= hi:
        raise _fail(name, f"must lie in [{lo:g}, {hi:g}], got {x:g}")
    return x


def check_vec(name: str, value: Any, dims: tuple[int, ...] = (2, 3), *, bound: float = 1e6) -> Vec:
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise _fail(
            name, f"expected a list of {' or '.join(map(str, dims))} numbers such as [9.0, 9.0], "
            f"got {type(value).__name__} {value!r:.40}"
        )
    if len(value) not in dims:
        raise _fail(name, f"expected {' or '.join(map(str, dims))} coordinates, got {len(value)}")
    out = []
    for i, v in enumerate(value):  # a float in range (NaN and inf fail the comparison) as is: no name built
        out.append(v if type(v) is float and -bound <= v <= bound
                   else check_float(f"{name}[{i}]", v, lo=-bound, hi=bound))
    return tuple(out)


def check_str(name: str, value: Any, *, max_len: int = MAX_ID_LEN) -> str:
    if not isinstance(value, str):
        raise _fail(name, f"expected a string, got {type(value).__name__}")
    if not 0 < len(value) <= max_len:
        raise _fail(name, f"must have 1 to {max_len} characters, got {len(value)}")
    return value


def check_bool(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise _fail(name, f"expected true or false, got {type(value).__name__}")
    return value


def check_pwm(name: str, value: Any) -> tuple[int, ...]:
    """1 to 16 PWMs [us], integers in [0, 65535] (MAVLink SERVO_OUTPUT_RAW's uint16 fields)."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
        raise _fail(name, f"expected a list of 1 to 16 integer PWMs [us] such as [1500, 1500], "
                          f"got {type(value).__name__} {value!r:.40}")
    if not 1 <= len(value) <= 16:
        raise _fail(name, f"expected 1 to 16 PWMs, got {len(value)}")
    for i, x in enumerate(value):
        if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x <= 65535:
            raise _fail(f"{name}[{i}]", f"expected an integer PWM in [0, 65535] us, got {x!r:.40}")
    return tuple(int(x) for x in value)


def check_matrix(name: str, value: Any, n: int) -> tuple[tuple[float, ...], ...]:
    """A symmetric ``n`` x ``n`` matrix (list of rows) of finite numbers with a non-negative diagonal."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) or len(value) != n:
        raise _fail(name, f"expected {n} rows of {n} numbers, got {value!r:.60}")
    rows = tuple(check_vec(f"{name}[{i}]", r, (n,)) for i, r in enumerate(value))
    for i in range(n):
        if rows[i][i] < 0.0:
            raise _fail(name, f"diagonal entry [{i}][{i}] is a variance and must be >= 0, got {rows[i][i]:g}")
        for j in range(i):
            if abs(rows[i][j] - rows[j][i]) > 1e-9 * max(1.0, abs(rows[i][j])):
                raise _fail(name, f"must be symmetric: [{i}][{j}] = {rows[i][j]:g} "
                                  f"but [{j}][{i}] = {rows[j][i]:g}")
    return rows


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise _fail(name, f"must be one of {', '.join(choices)}; got {value!r:.40}")
    return str(value)


def check_heading(name: str, value: Any) -> float:
    """A heading [deg] clockwise from north, given in [-360, 360], as [0, 360)."""
    return check_float(name, value, lo=-360.0, hi=360.0) % 360.0


def _vec_list(name: str, value: Any, *, max_len: int) -> tuple[Vec, ...]:
    if not isinstance(value, (list, tuple)):
        raise _fail(name, "expected a list of positions such as [[1.0, 2.0], [3.0, 4.0]]")
    if len(value) > max_len:
        raise _fail(name, f"at most {max_len} entries, got {len(value)}")
    out = tuple(check_vec(f"{name}[{i}]", v) for i, v in enumerate(value))
    if out and len({len(v) for v in out}) != 1:
        raise _fail(name, "all entries must have the same number of coordinates")
    return out


# --------------------------------------------------------------------------- base class
@dataclass(frozen=True, slots=True, kw_only=True)
class Message:
    """Base of all messages: a stamp, a schema number and dict conversion."""

    stamp: float
    KIND: ClassVar[str] = "message"

    def __post_init__(self) -> None:
        check_float("stamp", self.stamp, lo=0.0)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"schema": SCHEMA}
        for name in _names(type(self)):
            out[name] = _plain(getattr(self, name))
        return out

    @classmethod
    def from_dict(cls: type[T], d: Any) -> T:
        if not isinstance(d, dict):
            raise ProtocolError(
                f"a {cls.KIND} must be a map/object with string keys, got {type(d).__name__}"
            )
        schema = d.get("schema", SCHEMA)
        if schema != SCHEMA:
            raise ProtocolError(f"field 'schema': this service speaks schema {SCHEMA}, got {schema!r}",
                                field="schema")
        kwargs = {name: d[name] for name in _names(cls) if name in d}
        try:
            return cls(**kwargs)
        except TypeError as exc:  # missing required field
            missing = [f.name for f in fields(cls) if f.name not in d and _required(f)]
            raise ProtocolError(
                f"a {cls.KIND} needs field(s) {', '.join(repr(m) for m in missing)}; "
                f"add {'it' if len(missing) == 1 else 'them'}",
                field=missing[0] if missing else None,
            ) from exc


def _required(f: Any) -> bool:
    from dataclasses import MISSING

    return bool(f.default is MISSING and f.default_factory is MISSING)


_FIELD_NAMES: dict[type, tuple[str, ...]] = {}


def _names(cls: type) -> tuple[str, ...]:
    """The field names of a message class (``dataclasses.fields`` once per class: it is not free)."""
    names = _FIELD_NAMES.get(cls)
    if names is None:
        names = _FIELD_NAMES[cls] = tuple(f.name for f in fields(cls))
    return names


#: values that are their own wire form (checked by exact type: an Enum member of a str or int
#: Enum is not one of them)
_SCALARS = frozenset({float, int, str, bool, type(None)})


def _plain(v: Any) -> Any:
    t = type(v)
    if t in _SCALARS:
        return v
    if t is tuple:
        return [x if type(x) in _SCALARS else _plain(x) for x in v]
    if isinstance(v, Enum):
        return v.value
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v


def unknown_fields(cls: type[Message], d: Any) -> list[str]:
    """Field names in ``d`` that ``cls`` does not know (for a warn-once log)."""
    if not isinstance(d, dict):
        return []
    known = {f.name for f in fields(cls)} | {"schema"}
    return sorted(str(k) for k in d if k not in known)


# --------------------------------------------------------------------------- messages
#: A goal's planning cost (docs/planner.md, "Current-aware costs"): the shortest path, the fastest or the
#: cheapest in drag energy under the estimated current.
PLAN_COSTS = ("distance", "time", "energy")


@dataclass(frozen=True, slots=True, kw_only=True)
class Goal(Message):
    """A new goal (replaces the current one). ``position`` [m] in the local NED frame."""

    KIND: ClassVar[str] = "Goal"
    position: Vec
    id: str | None = None
    speed: float | None = None  # desired speed over ground |v_d| [m/s]
    heading: float | None = None  # [deg] from north, clockwise: held on the way and at the goal
    cost: str | None = None  # one of PLAN_COSTS; None: the planner's configured cost

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        object.__setattr__(self, "position", check_vec("position", self.position))
        if self.cost is not None:
            check_choice("cost", self.cost, PLAN_COSTS)
        if self.id is not None:
            check_str("id", self.id)
        if self.speed is not None:
            object.__setattr__(self, "speed", check_float("speed", self.speed, lo=1e-3, hi=MAX_SPEED))
        if self.heading is not None:
            object.__setattr__(self, "heading", check_heading("heading", self.heading))


@dataclass(frozen=True, slots=True, kw_only=True)
class MapUpdate(Message):
    """Obstacles added / removed, as positions [m] in the local NED frame (the cell holding each
    point changes). ``id`` optional, echoed in events."""

    KIND: ClassVar[str] = "MapUpdate"
    add: tuple[Vec, ...] = ()
    remove: tuple[Vec, ...] = ()
    id: str | None = None

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        object.__setattr__(self, "add", _vec_list("add", self.add, max_len=MAX_MAP_CELLS))
        object.__setattr__(self, "remove", _vec_list("remove", self.remove, max_len=MAX_MAP_CELLS))
        if not self.add and not self.remove:
            raise ProtocolError("a MapUpdate needs a non-empty 'add' or 'remove' list of positions",
                                field="add")
        if self.id is not None:
            check_str("id", self.id)


def split_map_update(*, stamp: float, add: Any = (), remove: Any = (), id: str,
                     chunk: int = MAP_UPDATE_CHUNK) -> list[MapUpdate]:
    """One change of any size as MapUpdates of at most ``chunk`` positions each, the additions
    first, then the removals (the order one MapUpdate applies them in), with ids
    ``{id}#{k}/{n}`` (k from 1) so each one's ``map_updated`` event can be matched."""
    if not isinstance(chunk, int) or not 1 <= chunk <= MAX_MAP_CELLS:
        raise _fail("chunk", f"must be an integer in 1..{MAX_MAP_CELLS}, got {chunk!r}")
    add, remove = _vec_list("add", add, max_len=10**8), _vec_list("remove", remove, max_len=10**8)
    parts = [("add", add[i:i + chunk]) for i in range(0, len(add), chunk)]
    parts += [("remove", remove[i:i + chunk]) for i in range(0, len(remove), chunk)]
    if not parts:
        raise ProtocolError("a map change needs at least one position to add or remove", field="add")
    check_str("id", id)
    return [MapUpdate(stamp=stamp, id=f"{id}#{k}/{len(parts)}", **{name: pts})
            for k, (name, pts) in enumerate(parts, 1)]


@dataclass(frozen=True, slots=True, kw_only=True)
class _GoalCommand(Message):
    """An operator's order about the current goal: with ``goal_id``, only if that is the goal it
    is about (so a late order never acts on a newer goal); ``reason`` is quoted in the answer."""

    goal_id: str | None = None
    reason: str | None = None

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        if self.goal_id is not None:
            check_str("goal_id", self.goal_id)
        if self.reason is not None:
            check_str("reason", self.reason, max_len=200)


@dataclass(frozen=True, slots=True, kw_only=True)
class Cancel(_GoalCommand):
    """Stop pursuing the current goal (the vehicle holds where it is)."""

    KIND: ClassVar[str] = "Cancel"


@dataclass(frozen=True, slots=True, kw_only=True)
class Resume(_GoalCommand):
    """Continue the goal the controller suspended when someone else took the vehicle (an
    ``override``): the controller engages the vehicle again (GUIDED, armed) and flies on."""

    KIND: ClassVar[str] = "Resume"


@dataclass(frozen=True, slots=True, kw_only=True)
class Plan(Message):
    """The path the vehicle should follow now. Waypoints [m], length [m]."""

    KIND: ClassVar[str] = "Plan"
    goal_id: str
    waypoints: tuple[Vec, ...]
    length: float
    method: str
    speed: float  # desired speed over ground |v_d| [m/s]
    seq: int = 0  # plan revision for this goal, 0 = first
    reason: str = "goal"  # goal | deviation | map
    planning_ms: float = 0.0
    heading: float | None = None  # [deg] the goal's heading, None: the vehicle keeps its own
    cost: str | None = None  # the planning cost (PLAN_COSTS); None: distance (a sender before the field)
    current: Vec | None = None  # [m/s] the uniform current a time / energy plan assumed
    #: the id of the CurrentField a time / energy plan was solved in (``current`` is then the field's value
    #: at the plan's start); None: the uniform ``current`` (a reader before the field ignores it)
    current_field: str | None = None

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        if self.current_field is not None:
            check_str("current_field", self.current_field)
        if self.heading is not None:
            object.__setattr__(self, "heading", check_heading("heading", self.heading))
        if self.cost is not None:
            check_choice("cost", self.cost, PLAN_COSTS)
        if self.current is not None:
            object.__setattr__(self, "current", check_vec("current", self.current, bound=MAX_SPEED))
        check_str("goal_id", self.goal_id)
        wps = _vec_list("waypoints", self.waypoints, max_len=MAX_WAYPOINTS)
        if not wps:
            raise _fail("waypoints", "a plan needs at least one waypoint")
        object.__setattr__(self, "waypoints", wps)
        object.__setattr__(self, "length", check_float("length", self.length, lo=0.0))
        check_str("method", self.method)
        object.__setattr__(self, "speed", check_float("speed", self.speed, lo=1e-3, hi=MAX_SPEED))
        if isinstance(self.seq, bool) or not isinstance(self.seq, int) or self.seq < 0:
            raise _fail("seq", "must be a non-negative integer")
        check_str("reason", self.reason)
        object.__setattr__(self, "planning_ms", check_float("planning_ms", self.planning_ms, lo=0.0))


@dataclass(frozen=True, slots=True, kw_only=True)
class NavState(Message):
    """The vehicle's navigation solution, from its MAVLink telemetry.

    ``velocity`` is over ground [m/s]; ``water_velocity`` is through the water when the vehicle
    reports it, else None; ``commanded`` is the velocity setpoint (through the water,
    [m/s]) the vehicle has been obeying since the previous NavState (zero while it is not
    engaged), or None.

    Optional, for the current estimator on an autopilot with an over-ground velocity loop
    (ArduSub GUIDED): ``motor_pwm`` the thruster PWMs [us] in servo order (SERVO_OUTPUT_RAW
    servo1.., the motors of the frame first; 1 to 16 integers in [0, 65535]), and
    ``dvl_water_velocity`` a DVL water-track velocity through the water [m/s] in the local NED
    frame (rotated from the instrument's body frame by the attitude), only while the DVL has
    water lock (None otherwise).
    """

    KIND: ClassVar[str] = "NavState"
    position: Vec
    velocity: Vec
    attitude: Vec = (0.0, 0.0, 0.0)  # roll, pitch, yaw [rad]
    depth: float = 0.0  # [m], positive down
    armed: bool = False
    mode: str = "UNKNOWN"
    water_velocity: Vec | None = None
    commanded: Vec | None = None
    link_ok: bool = True
    motor_pwm: tuple[int, ...] | None = None  # SERVO_OUTPUT_RAW servo1.. [us]
    dvl_water_velocity: Vec | None = None  # DVL water track in local NED [m/s], while locked

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        pos = check_vec("position", self.position)
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "velocity", check_vec("velocity", self.velocity, (len(pos),)))
        object.__setattr__(self, "attitude", check_vec("attitude", self.attitude, (3,)))
        object.__setattr__(self, "depth", check_float("depth", self.depth))
        check_bool("armed", self.armed)
        check_str("mode", self.mode)
        for name in ("water_velocity", "commanded", "dvl_water_velocity"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, check_vec(name, v, (len(pos),)))
        check_bool("link_ok", self.link_ok)
        if self.motor_pwm is not None:
            object.__setattr__(self, "motor_pwm", check_pwm("motor_pwm", self.motor_pwm))


@dataclass(frozen=True, slots=True, kw_only=True)
class Origin(Message):
    """The vehicle's EKF origin: where local NED (0, 0, 0) lies on the Earth.

    ``latitude``, ``longitude`` [deg] (WGS-84); ``altitude`` [m] above mean sea level (MAVLink
    GPS_GLOBAL_ORIGIN / HOME_POSITION). Needed to place a georeferenced map (docs/ICD.md,
    "Frames and units").
    """

    KIND: ClassVar[str] = "Origin"
    latitude: float
    longitude: float
    altitude: float = 0.0

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        object.__setattr__(self, "latitude", check_float("latitude", self.latitude, lo=-90.0, hi=90.0))
        object.__setattr__(self, "longitude",
                           check_float("longitude", self.longitude, lo=-180.0, hi=180.0))
        object.__setattr__(self, "altitude", check_float("altitude", self.altitude, lo=-1e4, hi=1e5))


@dataclass(frozen=True, slots=True, kw_only=True)
class CurrentEstimate(Message):
    """Estimated water current at the vehicle [m/s] with its 1-sigma uncertainty [m/s].

    ``source``: where the through-water velocity of the latest fused sample came from
    (:class:`EstimateSource`: a DVL water track, the thrust-drag model from the motor PWMs, the
    commanded velocity of a water-relative vehicle, or ``none``: nothing fused recently; a
    sender that predates the field is read as ``none``); ``covariance`` [m^2/s^2] the full
    covariance of ``velocity`` (rows; its diagonal is ``sigma`` squared), or None; ``model_sigma``
    [m/s] per axis the part of ``sigma`` that is the thrust model's systematic error (a bias that
    waiting does not shrink; None: none, e.g. a DVL water track). :attr:`filter_sigma` is the rest.
    """

    KIND: ClassVar[str] = "CurrentEstimate"
    velocity: Vec
    sigma: Vec
    samples: int = 0
    valid: bool = True
    source: EstimateSource = EstimateSource.NONE
    covariance: tuple[tuple[float, ...], ...] | None = None
    model_sigma: Vec | None = None

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        v = check_vec("velocity", self.velocity, bound=MAX_SPEED)
        object.__setattr__(self, "velocity", v)
        s = check_vec("sigma", self.sigma, (len(v),))
        if min(s) < 0:
            raise _fail("sigma", "standard deviations must be >= 0")
        object.__setattr__(self, "sigma", s)
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 0:
            raise _fail("samples", "must be a non-negative integer")
        check_bool("valid", self.valid)
        object.__setattr__(self, "source", EstimateSource(check_choice("source", self.source,
                                                                        ESTIMATE_SOURCES)))
        if self.covariance is not None:
            object.__setattr__(self, "covariance", check_matrix("covariance", self.covariance, len(v)))
        if self.model_sigma is not None:
            m = check_vec("model_sigma", self.model_sigma, (len(v),))
            if min(m) < 0 or any(a > b * (1.0 + 1e-9) + 1e-12 for a, b in zip(m, s, strict=True)):
                raise _fail("model_sigma", "must be >= 0 and at most sigma on every axis")
            object.__setattr__(self, "model_sigma", m)

    @property
    def speed(self) -> float:
        return math.sqrt(sum(c * c for c in self.velocity))

    @property
    def filter_sigma(self) -> Vec:
        """[m/s] the filter's own 1-sigma per axis: ``sigma`` without ``model_sigma`` (what
        averaging and waiting reduce)."""
        if self.model_sigma is None:
            return self.sigma
        pairs = zip(self.sigma, self.model_sigma, strict=True)
        return tuple(math.sqrt(max(0.0, a * a - b * b)) for a, b in pairs)


@dataclass(frozen=True, slots=True, kw_only=True)
class Setpoint(Message):
    """A setpoint just sent to the vehicle, with its parts (paper eqs. 4-5) [m/s]:
    ``v_plan = v_desired - v_current`` (the paper's v_plan, the velocity through the water that
    makes good v_d; saturated at the top speed through the water), ``v_sent`` what was sent
    (``v_plan`` for a ``water_relative`` vehicle, the feasible over-ground velocity along the
    path for an ``over_ground`` one, ``v_desired`` with compensation off), ``semantics`` what the
    vehicle takes its velocity setpoints to mean and ``feasible`` whether a positive speed over
    ground along the path is reachable in the current. An old sender's Setpoint has
    ``v_sent = v_plan``, ``semantics = "water_relative"``, ``feasible = True``."""

    KIND: ClassVar[str] = "Setpoint"
    goal_id: str | None
    v_desired: Vec
    v_current: Vec
    v_plan: Vec
    compensation: bool = True
    saturated: bool = False
    cross_track: float = 0.0  # [m]
    distance_to_go: float = 0.0  # [m]
    v_sent: Vec | None = None  # None: the same as v_plan
    #: an old sender's Setpoint (before the field) was for a water-relative vehicle
    semantics: VelocitySemantics = VelocitySemantics.WATER_RELATIVE
    feasible: bool = True
    heading: float | None = None  # [deg] heading commanded with it; None: left to the vehicle

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        if self.goal_id is not None:
            check_str("goal_id", self.goal_id)
        if self.heading is not None:
            object.__setattr__(self, "heading", check_heading("heading", self.heading))
        vd = check_vec("v_desired", self.v_desired, bound=MAX_SPEED)
        object.__setattr__(self, "v_desired", vd)
        object.__setattr__(self, "v_current", check_vec("v_current", self.v_current, (len(vd),)))
        object.__setattr__(self, "v_plan", check_vec("v_plan", self.v_plan, (len(vd),)))
        sent = self.v_plan if self.v_sent is None else self.v_sent
        object.__setattr__(self, "v_sent", check_vec("v_sent", sent, (len(vd),)))
        check_bool("compensation", self.compensation)
        check_bool("saturated", self.saturated)
        check_bool("feasible", self.feasible)
        if self.semantics not in VELOCITY_SEMANTICS:
            raise _fail("semantics", f"must be one of {', '.join(VELOCITY_SEMANTICS)}, "
                                    f"got {self.semantics!r}")
        object.__setattr__(self, "semantics", VelocitySemantics(self.semantics))
        object.__setattr__(self, "cross_track", check_float("cross_track", self.cross_track, lo=0.0))
        object.__setattr__(self, "distance_to_go",
                           check_float("distance_to_go", self.distance_to_go, lo=0.0))


@dataclass(frozen=True, slots=True, kw_only=True)
class Event(Message):
    """What happened, for people and scripts."""

    KIND: ClassVar[str] = "Event"
    source: str
    kind: str
    level: str = "info"
    message: str = ""
    goal_id: str | None = None
    data: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        check_str("source", self.source)
        _check_event_fields(self)


def _check_event_fields(e: Event | Notice) -> None:
    """The fields an Event shares with the Notice it is made from."""
    check_str("kind", e.kind)
    check_choice("level", e.level, LEVELS)
    if not isinstance(e.message, str):
        raise _fail("message", "expected a string")
    if e.goal_id is not None:
        check_str("goal_id", e.goal_id)
    if not isinstance(e.data, dict):
        raise _fail("data", "expected a map")


@dataclass(frozen=True, slots=True, kw_only=True)
class Notice:
    """An event a pure core decided on, before the adapter stamps it with the time and its
    service name and publishes it as an :class:`Event`."""

    kind: str
    message: str
    level: str = "info"
    goal_id: str | None = None
    data: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _check_event_fields(self)


@dataclass(frozen=True, slots=True, kw_only=True)
class Status(Message):
    """A service's health, answered on ``uuv/{v}/status/{service}``."""

    KIND: ClassVar[str] = "Status"
    service: str
    state: str
    uptime_s: float = 0.0
    details: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        check_str("service", self.service)
        check_str("state", self.state)
        object.__setattr__(self, "uptime_s", check_float("uptime_s", self.uptime_s, lo=0.0))
        if not isinstance(self.details, dict):
            raise _fail("details", "expected a map")


@dataclass(frozen=True, slots=True, kw_only=True)
class Truth(Message):
    """Ground truth from the simulator: position [m], velocity over ground [m/s], true
    current [m/s]."""

    KIND: ClassVar[str] = "Truth"
    position: Vec
    velocity: Vec
    current: Vec
    collided: bool
    armed: bool
    mode: str
    water_velocity: Vec | None = None
    sim_time: float = 0.0  # [s] since the simulator started
    collisions: int = 0

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        pos = check_vec("position", self.position)
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "velocity", check_vec("velocity", self.velocity, (len(pos),)))
        object.__setattr__(self, "current", check_vec("current", self.current, (len(pos),)))
        if self.water_velocity is not None:
            object.__setattr__(self, "water_velocity",
                               check_vec("water_velocity", self.water_velocity, (len(pos),)))
        check_bool("collided", self.collided)
        check_bool("armed", self.armed)
        check_str("mode", self.mode)
        object.__setattr__(self, "sim_time", check_float("sim_time", self.sim_time, lo=0.0))


#: Dvl.tracking: what the DVL's velocity is relative to (Water Linked's ``tracking_mode``)
DVL_TRACKING = ("bottom", "water")


@dataclass(frozen=True, slots=True, kw_only=True)
class Dvl(Message):
    """One report of a Doppler velocity log (docs/ICD.md, "Dvl"; docs/dvl.md): velocities in the
    DVL's frame (x forward, y right, z down; the instrument mounted along the vehicle's body,
    its mounting rotation applied by the device) [m/s].

    ``tracking`` ``bottom``: ``bottom_velocity`` is the velocity over the seafloor (None without
    bottom lock); ``water``: ``water_velocity`` is the velocity through the water (None without
    a valid water track). ``valid`` the device's velocity_valid; ``altitude`` [m] above the
    seafloor (None when not measured); ``fom`` [m/s] the figure of merit (the velocity's standard
    deviation); ``covariance`` 3 x 3 [m^2/s^2]; ``dt`` [s] since the device's previous report;
    ``beams_valid`` per transducer; ``status`` the device's (0 = normal); ``stamp`` the time of
    validity (UNIX [s]) when the device gives one, else the time received. ``position`` [m] and
    ``position_std`` [m]: the device's dead reckoning (the latest ``position_local``, in the frame
    of the DVL at its last reset), when it sends one."""

    KIND: ClassVar[str] = "Dvl"
    tracking: str = "bottom"
    valid: bool = False
    bottom_velocity: Vec | None = None
    water_velocity: Vec | None = None
    altitude: float | None = None
    fom: float = 0.0
    covariance: tuple[tuple[float, ...], ...] | None = None
    dt: float = 0.0
    beams_valid: tuple[bool, ...] = ()
    status: int = 0
    position: Vec | None = None
    position_std: float | None = None

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        check_choice("tracking", self.tracking, DVL_TRACKING)
        check_bool("valid", self.valid)
        for name in ("bottom_velocity", "water_velocity", "position"):
            v = getattr(self, name)
            if v is not None:
                bound = 1e5 if name == "position" else 100.0
                object.__setattr__(self, name, check_vec(name, v, (3,), bound=bound))
        if self.altitude is not None:
            object.__setattr__(self, "altitude", check_float("altitude", self.altitude, lo=0.0, hi=1e4))
        object.__setattr__(self, "fom", check_float("fom", self.fom, lo=0.0, hi=1e3))
        if self.covariance is not None:
            object.__setattr__(self, "covariance", check_matrix("covariance", self.covariance, 3))
        object.__setattr__(self, "dt", check_float("dt", self.dt, lo=0.0, hi=1e4))
        if not isinstance(self.beams_valid, (list, tuple)) or len(self.beams_valid) > 8:
            raise _fail("beams_valid", "expected a list of at most 8 booleans")
        object.__setattr__(self, "beams_valid", tuple(check_bool("beams_valid", b) for b in self.beams_valid))
        if isinstance(self.status, bool) or not isinstance(self.status, int):
            raise _fail("status", f"expected an integer, got {self.status!r:.40}")
        if self.position_std is not None:
            object.__setattr__(self, "position_std", check_float("position_std", self.position_std, lo=0.0))


#: CurrentField limits (docs/ICD.md, "CurrentField"): float32 values in all (nodes x components), i.e. a
#: payload of up to 16 MiB; the fastest current accepted [m/s]; nodes per axis at least
MAX_FIELD_VALUES = 1 << 22
MAX_FIELD_SPEED = 10.0
#: [bytes] the input limit the planner applies to a CurrentField (its values plus the other fields)
FIELD_MAX_PAYLOAD = 4 * MAX_FIELD_VALUES + 65536


@dataclass(frozen=True, slots=True, kw_only=True)
class CurrentField(Message):
    """A water-current field for the planner's ``time`` / ``energy`` goals (docs/ICD.md, "CurrentField").

    A regular grid of ``shape`` nodes (2 or 3 axes, each >= 2; the map's axes x north, y east[, z down]),
    node ``(i, j[, k])`` at ``origin + (i, j[, k]) * spacing`` [m] in the local NED frame (its own grid,
    placed like a map; the planner resamples it onto its cells); ``data`` the current at every node
    [m/s], components along the same axes, as float32 little-endian bytes in C order of shape
    ``shape + (len(shape),)``; ``id`` names it (echoed as ``Plan.current_field``); ``source`` where it
    comes from (``forecast``, ``model``, ``file``, ...); ``valid_until`` [UNIX s] after which it is not
    used (None: until replaced). In a JSON recording ``data`` is base64 text (read back as bytes)."""

    KIND: ClassVar[str] = "CurrentField"
    id: str
    shape: tuple[int, ...]
    origin: Vec
    spacing: Vec
    data: bytes
    source: str = "forecast"
    valid_until: float | None = None

    def __post_init__(self) -> None:
        Message.__post_init__(self)
        check_str("id", self.id)
        check_str("source", self.source, max_len=64)
        if self.valid_until is not None:
            object.__setattr__(self, "valid_until", check_float("valid_until", self.valid_until, lo=0.0))
        shp = self.shape
        if isinstance(shp, (str, bytes)) or not isinstance(shp, (list, tuple)) or len(shp) not in (2, 3):
            raise _fail("shape", f"expected 2 or 3 node counts such as [50, 40], got {shp!r:.40}")
        if not all(isinstance(n, int) and not isinstance(n, bool) and 2 <= n <= MAX_FIELD_VALUES
                   for n in shp):
            raise _fail("shape", f"every axis needs an integer of at least 2 nodes, got {list(shp)!r:.60}")
        shp = tuple(int(n) for n in shp)
        ndim = len(shp)
        count = math.prod(shp) * ndim
        if count > MAX_FIELD_VALUES:
            raise _fail("shape", f"{' x '.join(map(str, shp))} nodes x {ndim} components = {count} values "
                                 f"exceed the limit of {MAX_FIELD_VALUES}; send a coarser grid")
        object.__setattr__(self, "shape", shp)
        object.__setattr__(self, "origin", check_vec("origin", self.origin, (ndim,)))
        spacing = check_vec("spacing", self.spacing, (ndim,))
        if min(spacing) <= 0.0:
            raise _fail("spacing", f"node spacings must be > 0 [m], got {list(spacing)}")
        object.__setattr__(self, "spacing", spacing)
        raw = self.data
        if isinstance(raw, str):  # a JSON recording's base64 text
            try:
                raw = base64.b64decode(raw, validate=True)
            except (binascii.Error, ValueError):
                raise _fail("data", "text is not base64 (a JSON recording's form)") from None
        if not isinstance(raw, (bytes, bytearray, memoryview)):
            raise _fail("data", f"expected bytes (float32 little-endian), got {type(raw).__name__}")
        raw = bytes(raw)
        if len(raw) != 4 * count:
            raise _fail("data", f"expected {4 * count} bytes ({count} float32: {' x '.join(map(str, shp))} "
                                f"nodes x {ndim} components), got {len(raw)}")
        vals = np.frombuffer(raw, dtype="<f4").reshape(shp + (ndim,))
        if not np.all(np.isfinite(vals)):
            bad = np.argwhere(~np.isfinite(vals))[0]
            raise _fail("data", f"non-finite value (NaN or inf) at node {bad[:-1].tolist()}; every "
                                "component must be a finite number (fill land with 0)")
        top = float(np.sqrt((vals.astype(np.float64) ** 2).sum(axis=-1)).max())
        if top > MAX_FIELD_SPEED:
            raise _fail("data", f"a current of {top:.3g} m/s exceeds the limit of {MAX_FIELD_SPEED:g} m/s")
        object.__setattr__(self, "data", raw)

    def values(self) -> np.ndarray:
        """The field as a read-only float32 array of shape ``shape + (ndim,)`` [m/s]."""
        return np.frombuffer(self.data, dtype="<f4").reshape(self.shape + (len(self.shape),))

    @classmethod
    def from_array(cls, values: object, *, stamp: float, id: str, origin: Vec, spacing: Vec,
                   source: str = "forecast", valid_until: float | None = None) -> CurrentField:
        """A CurrentField from an array of shape ``nodes + (ndim,)`` [m/s] (converted to float32)."""
        a = np.asarray(values, dtype=np.float64)
        if a.ndim not in (3, 4) or a.shape[-1] != a.ndim - 1:
            raise _fail("data", f"expected an array of shape nodes + (ndim,), got {a.shape}")
        return cls(stamp=stamp, id=id, shape=tuple(int(n) for n in a.shape[:-1]), origin=tuple(origin),
                   spacing=tuple(spacing), data=a.astype("<f4").tobytes(), source=source,
                   valid_until=valid_until)
